"""Mutation audit: apply listed mutants one at a time and count how many the tests catch.

Usage (from the repository root; one command reapplies the whole audit)::

    python benchmarks/mutation.py                       # every mutant of benchmarks/mutants/*.toml
    python benchmarks/mutation.py --area stability      # benchmarks/mutants/stability.toml only
    python benchmarks/mutation.py --id stability-sigma-min --id ...
    python benchmarks/mutation.py --list                # the mutants, nothing run
    python benchmarks/mutation.py --json out/mutation.json

A mutant file ``benchmarks/mutants/<area>.toml`` lists mutants as::

    [[mutant]]
    id = "stability-static-force-sign"          # unique over all files
    file = "amb_validate/stability/loop.py"     # relative to the repository root
    old = "force = -gravity_force(params)"      # must occur exactly once in the file
    new = "force = gravity_force(params)"
    tests = ["tests/test_stability.py"]         # pytest arguments that should catch it (node ids allowed)
    why = "the static bearing force's sign"     # the bug it models

Each mutant runs in a fresh copy of the tree (never in the working tree: an interrupted audit leaves
nothing behind), with ``PYTHONPATH`` on the copy and a shared numba cache folder (the kernel cache is
keyed on the source, so every mutant of a kernel compiles its own).  A mutant is *caught* when pytest
fails (exit code 1) or crashes, *survived* when the listed tests pass, *invalid* when its ``old`` text is
not in the file exactly once (reported, not counted), *timeout* after ``--timeout`` seconds (counted as
caught, listed apart).  Exit code 0 when the score reaches ``--goal`` (default 0.9), else 1.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MUTANT_DIR = REPO / "benchmarks" / "mutants"
IGNORE = shutil.ignore_patterns(".git", ".venv", "__pycache__", "*.nbi", "*.nbc", "out", ".numba_cache",
                                ".pytest_cache", "*.egg-info", "build", "dist")


def load_mutants(areas: list[str] | None = None, ids: list[str] | None = None) -> list[dict]:
    """The mutants of ``benchmarks/mutants/*.toml`` (those of ``areas`` / with ``ids`` when given)."""
    mutants, seen = [], set()
    for path in sorted(MUTANT_DIR.glob("*.toml")):
        if areas and path.stem not in areas:
            continue
        with open(path, "rb") as fh:
            entries = tomllib.load(fh).get("mutant", [])
        for m in entries:
            missing = {"id", "file", "old", "new", "tests"} - set(m)
            if missing:
                raise SystemExit(f"{path.name}: mutant {m.get('id', '?')} lacks {sorted(missing)}")
            if m["id"] in seen:
                raise SystemExit(f"{path.name}: mutant id {m['id']} is used twice")
            seen.add(m["id"])
            if ids and m["id"] not in ids:
                continue
            mutants.append(dict(m, area=path.stem))
    return mutants


def run_mutant(m: dict, cache: Path, timeout: float, python: str) -> dict:
    """Apply ``m`` in a copy of the tree and run its tests; the outcome with its time."""
    t0 = time.perf_counter()
    source = (REPO / m["file"]).read_text()
    if source.count(m["old"]) != 1:
        return dict(m, outcome="invalid", seconds=0.0,
                    detail=f"'old' occurs {source.count(m['old'])} times in {m['file']}")
    with tempfile.TemporaryDirectory(prefix="mutant-") as tmp:
        tree = Path(tmp) / "tree"
        shutil.copytree(REPO, tree, ignore=IGNORE)
        (tree / m["file"]).write_text(source.replace(m["old"], m["new"]))
        env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache), MPLBACKEND="Agg")
        env.pop("NUMBA_DISABLE_JIT", None)
        cmd = [python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *m["tests"]]
        try:
            out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return dict(m, outcome="timeout", seconds=time.perf_counter() - t0, detail="")
    tail = (out.stdout.strip().splitlines() or [""])[-1]
    if out.returncode == 0:
        outcome = "survived"
    elif out.returncode in (4, 5):  # usage error / no tests collected: the mutant's test list is wrong
        outcome = "invalid"
        tail = f"pytest exit {out.returncode}: {tail or out.stderr.strip()[-300:]}"
    else:
        outcome = "caught"
    return dict(m, outcome=outcome, seconds=time.perf_counter() - t0, detail=tail)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--area", action="append", help="a mutant file's stem (repeatable)")
    ap.add_argument("--id", action="append", help="one mutant's id (repeatable)")
    ap.add_argument("--list", action="store_true", help="list the mutants and stop")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per mutant (default 900)")
    ap.add_argument("--goal", type=float, default=0.9, help="score the audit must reach (default 0.9)")
    ap.add_argument("--json", type=Path, help="write the outcomes as JSON here")
    ap.add_argument("--cache", type=Path, help="numba cache folder shared by the mutants (default: a temp dir)")
    args = ap.parse_args(argv)

    mutants = load_mutants(args.area, args.id)
    if args.list:
        for m in mutants:
            print(f"{m['id']:50s} {m['file']}  — {m.get('why', '')}")
        print(f"{len(mutants)} mutants")
        return 0
    if not mutants:
        print("no mutants selected")
        return 1
    cache = args.cache or Path(tempfile.mkdtemp(prefix="mutation-numba-"))
    results = []
    for i, m in enumerate(mutants, 1):
        r = run_mutant(m, cache, args.timeout, sys.executable)
        results.append(r)
        print(f"[{i:3d}/{len(mutants)}] {r['outcome']:8s} {r['seconds']:6.1f} s  {m['id']}"
              + (f"  ({r['detail']})" if r["outcome"] in ("survived", "invalid") else ""), flush=True)
    counted = [r for r in results if r["outcome"] != "invalid"]
    caught = [r for r in counted if r["outcome"] in ("caught", "timeout")]
    score = len(caught) / len(counted) if counted else 0.0
    print()
    print("| area | mutants | caught | survived | invalid |")
    print("|---|---|---|---|---|")
    for area in sorted({r["area"] for r in results}):
        rs = [r for r in results if r["area"] == area]
        print(f"| {area} | {len(rs)} | {sum(r['outcome'] in ('caught', 'timeout') for r in rs)} "
              f"| {sum(r['outcome'] == 'survived' for r in rs)} | {sum(r['outcome'] == 'invalid' for r in rs)} |")
    survivors = [r["id"] for r in counted if r["outcome"] == "survived"]
    print(f"\nscore {len(caught)}/{len(counted)} = {100 * score:.1f} % (goal {100 * args.goal:.0f} %)"
          + (f"; survivors: {', '.join(survivors)}" if survivors else ""))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"score": score, "results": results}, indent=1, default=str))
    return 0 if score >= args.goal else 1


if __name__ == "__main__":
    sys.exit(main())
