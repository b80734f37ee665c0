"""Regenerate the example figures of docs/stability.md:

- docs/stability_sensitivity.png: the measured sensitivity of the bundled synthetic injection recording
  data/recordings/inject_multisine_12k_noblocks.tdms (H1, 95 % bounds, coherence) with the linear
  model's (pid_nonlinear at its operating point, 12 000 r/min) dashed;
- docs/stability_campbell.png: the model's Campbell diagram, 500 to 20 000 r/min.

Run from the repository root: ``python docs/make_stability_figure.py``.
"""

from pathlib import Path

from amb_validate.plot import figure_png
from amb_validate.plot.stability import plot_campbell, plot_measured_sensitivity
from amb_validate.stability.measured import sensitivity_files
from amb_validate.stability import stability_files

ROOT = Path(__file__).resolve().parents[1]


def main():
    model = stability_files(model_options={"amb_force_law": "pid_nonlinear"}, rpm_range=(500, 20000, 160))
    est = sensitivity_files(ROOT / "data" / "recordings" / "inject_multisine_12k_noblocks.tdms")
    (ROOT / "docs" / "stability_sensitivity.png").write_bytes(figure_png(plot_measured_sensitivity(est, model=model), dpi=80))
    (ROOT / "docs" / "stability_campbell.png").write_bytes(figure_png(plot_campbell(model), dpi=80))


if __name__ == "__main__":
    main()
