"""numba's compiled kernels can never be stale (issue 26, item 1).

Reference: an empty cache.  Whatever the cache held, a run must give exactly what the same source gives
compiled from nothing.  The bug guarded: numba's ``cache=True`` keys a kernel on its own file only, so
after an edit of the eq. 5 bearing force in ``_rhs.py`` the stepper of ``_stepping.py`` (which inlines
it) was loaded from the cache with the OLD force (issue 26 measured p-p 1.4731e-05 m against an empty
cache's 1.3812e-05 m).  The test edits that callee in a copy of the package, as a user's editable
install or ``git pull`` would, and runs in fresh processes on one shared cache folder.

Mutants checked against it: the key hashing the stepper's file only (the stale p-p comes back), the
locator not registered (numba's own in-tree cache: stale), ``cache_is_cold`` looking at another key.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import amb_validate

#: one simulation whose p-p depends on the eq. 5 force; prints whether the cache was cold, and the p-p
RUN = """
import json
from amb_validate.sim._jit_cache import cache_is_cold, cache_dir
import amb_validate as av
cold = cache_is_cold()
r = av.simulate(av.load_params(), t_end=0.01, blocks=False, progress=False)
d = r.to_dataset()["displacement"].sel(plane="left", axis="x").values
print(json.dumps({"cold": cold, "ptp": float(d.max() - d.min()), "dir": str(cache_dir()), "file": av.__file__}))
"""

EQ5_FORCE = "f = kk * s + cc * sd"


def _copy_package(dest: Path) -> Path:
    src = Path(amb_validate.__file__).resolve().parent
    shutil.copytree(src, dest / "amb_validate", ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    return dest / "amb_validate"


def _run(pkg_parent: Path, cache: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(pkg_parent), NUMBA_CACHE_DIR=str(cache))
    env.pop("NUMBA_DISABLE_JIT", None)  # the compiled cache itself is under test
    out = subprocess.run([sys.executable, "-c", RUN], capture_output=True, text=True, env=env, timeout=900,
                         cwd=str(pkg_parent))
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(result["file"]).resolve().is_relative_to(pkg_parent.resolve()), result["file"]  # the copy ran
    return result


@pytest.mark.slow
def test_a_callee_edit_is_never_served_from_a_stale_cache(tmp_path):
    pkg = _copy_package(tmp_path / "src")
    shared = tmp_path / "cache"
    first = _run(pkg.parent, shared)
    assert first["cold"] is True
    again = _run(pkg.parent, shared)
    assert again["cold"] is False and again["ptp"] == first["ptp"]  # the cache serves the same source

    rhs = pkg / "sim" / "_rhs.py"
    text = rhs.read_text()
    assert text.count(EQ5_FORCE) == 1, "the eq. 5 force line moved: update this test"
    rhs.write_text(text.replace(EQ5_FORCE, "f = 1.5 * kk * s + cc * sd"))

    edited = _run(pkg.parent, shared)
    assert edited["cold"] is True  # cache_is_cold answers for the edited source's key
    assert edited["dir"] != first["dir"]
    fresh = _run(pkg.parent, tmp_path / "empty")
    assert edited["ptp"] == fresh["ptp"]  # exactly what an empty cache compiles
    assert abs(edited["ptp"] - first["ptp"]) > 1e-3 * first["ptp"]  # and the edit did change the physics


def test_the_key_covers_every_sim_source_file(tmp_path):
    """The key changes with the bytes of any file in amb_validate/sim, and with nothing else there."""
    from amb_validate.sim._jit_cache import source_key

    pkg = _copy_package(tmp_path)
    sim = pkg / "sim"
    base = source_key(sim)
    assert source_key(sim) == base
    for path in sorted(sim.glob("*.py")):
        original = path.read_bytes()
        path.write_bytes(original + b"\n# edited\n")
        assert source_key(sim) != base, path.name
        path.write_bytes(original)
    assert source_key(sim) == base
    (sim / "notes.txt").write_text("not a source")
    assert source_key(sim) == base


def test_every_kernel_module_takes_njit_from_the_keyed_cache():
    """A kernel module that imports numba's njit directly would define its kernels before (or without)
    the locator: its cache would be keyed on its own file again."""
    sim = Path(amb_validate.__file__).resolve().parent / "sim"
    offenders = [p.name for p in sim.glob("*.py")
                 if p.name != "_jit_cache.py" and ("from numba import njit" in p.read_text()
                                                   or "numba.njit" in p.read_text()
                                                   or "@jit" in p.read_text())]
    assert not offenders
    from amb_validate.sim import _jit_cache, kernels

    assert kernels.integrate_core._cache._impl.locator.__class__ is _jit_cache.KernelCacheLocator


def test_the_folder_honours_numba_cache_dir_and_prunes_old_keys(tmp_path, monkeypatch):
    from amb_validate.sim import _jit_cache as jc

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "user"))
    assert jc._resolve_cache_dir("abc") == tmp_path / "user" / "amb_validate-abc"
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    root = tmp_path / "xdg" / "amb_validate" / "numba"
    for i in range(jc.KEEP_KEYS + 3):
        (root / f"old{i:02d}").mkdir(parents=True)
        os.utime(root / f"old{i:02d}", (1000 + i, 1000 + i))
    assert jc._resolve_cache_dir("new") == root / "new"
    kept = sorted(p.name for p in root.iterdir())
    assert "new" in kept and len(kept) == jc.KEEP_KEYS + 1
    assert "old00" not in kept and f"old{jc.KEEP_KEYS + 2:02d}" in kept  # the oldest went


def test_an_unwritable_cache_falls_back_to_a_private_folder(tmp_path, monkeypatch):
    from amb_validate.sim import _jit_cache as jc

    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocker))
    path = jc._resolve_cache_dir("k")
    assert path.is_dir() and "amb_validate-numba-k-" in path.name
