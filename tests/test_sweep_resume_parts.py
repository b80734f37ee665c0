"""A sweep killed before it consolidated resumes from its part files (issue 16 E: the interrupted-sweep
test consolidated on the way out, so a resume that never read ``sweep.nc.parts/`` survived).

In process and fast: the consolidation is made to fail as a kill at that moment would (the part files
flushed so far stay, the store file is never written).  References: the part files on disk (counted
here), and an uninterrupted run of the same sweep into another store, whose numbers the resumed store
must equal bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from amb_validate.sweep import SweepSpec, run_sweep
from amb_validate.sweep.store import SweepStore

T_END = 0.02
SPEEDS = [9000.0, 12000.0, 15000.0]


def spec():
    return SweepSpec(grid={"rpm": SPEEDS}, t_end=T_END, paper_window=(0.0, T_END), steady_window=(0.01, T_END))


def test_resume_reads_the_part_files_of_a_killed_sweep(tmp_path, monkeypatch):
    reference = run_sweep(spec(), engine="serial", store=tmp_path / "ref.nc", progress=False).to_dataset()
    store = tmp_path / "sweep.nc"

    def killed(self):
        raise KeyboardInterrupt  # SIGKILL-like: no consolidation

    with monkeypatch.context() as m:
        m.setattr(SweepStore, "consolidate", killed)
        with pytest.raises(KeyboardInterrupt):
            run_sweep(spec(), engine="serial", store=store, flush_seconds=0.0, progress=False)
    parts = sorted(store.with_name("sweep.nc.parts").glob("part-*.nc"))
    assert not store.exists() and len(parts) == len(SPEEDS)  # one part per finished point, nothing consolidated
    again = run_sweep(spec(), engine="serial", store=store, progress=False)
    assert again.stats["reused"] == len(SPEEDS) and again.stats["computed"] == 0
    got = again.to_dataset()
    for name in ("ptp_paper", "amplitude_1x", "status", "steps"):
        np.testing.assert_array_equal(np.asarray(got[name].values).astype(str) if got[name].dtype.kind in "OU"
                                      else got[name].values, np.asarray(reference[name].values).astype(str)
                                      if reference[name].dtype.kind in "OU" else reference[name].values, err_msg=name)
    assert store.exists() and not store.with_name("sweep.nc.parts").exists()
