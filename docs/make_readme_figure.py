"""Make docs/readme_orbit.png, the README's picture, from the bundled synthetic recording.

Run from the repository root:  python docs/make_readme_figure.py
The recording is the rig emulator's output (see data/recordings/README.md), not a real rig.
"""

from __future__ import annotations

from pathlib import Path

import amb_validate as av
from amb_validate.plot.simulation import plot_simulation

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    raw = av.read(ROOT / "data" / "recordings" / "rig12k_blocks.tdms")
    meas = av.to_displacement(raw, av.load_rig(ROOT / "data" / "rigs" / "emulator_rig.toml"))
    window = meas.sel(time=slice(0.0, 0.05))  # ten revolutions: the orbit stays readable
    fig = plot_simulation(window, plane="left", axis="x",
                          title="bundled synthetic recording rig12k_blocks.tdms: 12 000 r/min, with blocks, left plane")
    out = ROOT / "docs" / "readme_orbit.png"
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
