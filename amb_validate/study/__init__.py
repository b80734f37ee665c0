"""The reproduction study of the paper's 30–35 % claim (issue 7): readings, start states, ensembles.

``readings`` names every reading of the paper the study runs (the physically consistent defaults, the
paper read literally, and the combinations between them), the start states ("after AMB works": rotor
centred, or lifted off the touchdown bearing) and the initial block placements of an ensemble.
``numerics`` tests the numerical hypothesis: the reduction under the solver settings the paper's
"variable time-step fourth order Runge-Kutta" could have had (ode45-like DOPRI5, Fehlberg 4(5),
fixed-step RK4), from loose to converged.
"""
