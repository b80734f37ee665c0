"""The incremental, resumable netCDF store of a sweep (:class:`SweepStore`): part files flushed atomically, consolidated at the end; the result's layout (:data:`DATASET_LAYOUT`).
"""

from __future__ import annotations

import contextlib
import json
import os
import time as _time
import uuid
from pathlib import Path

import numpy as np

from amb_validate._atomic import write_netcdf_atomic
from amb_validate.errors import InputError
from amb_validate.model.params import Params
from amb_validate.sweep.point import POINT_VARS, REDUCTIONS, RUN_METRICS
from amb_validate.sweep.spec import AXES, BLOCKS, PLANES, SCHEMA, ResolvedSweep


DATASET_LAYOUT = """\
dims      <grid dims in spec order, rpm first> [, draw], blocks = [with, without], plane, axis
coords    each grid dim (rpm [r/min], parameters in SI, options as given); draw = 0..n_draws-1
vars      <random variable>(draw): the drawn values;  done(<sweep dims>) bool
          ptp_paper, ptp_steady, amplitude_1x, mean_position [m], phase_1x [rad] (<sweep dims>, blocks, plane, axis)
          impacts, steps, rejected_steps (int), max_impact_force [N], wall_time [s],
          status, error, warning (str) (<sweep dims>, blocks)
          reduction_ptp_paper, reduction_ptp_steady, reduction_1x [-] (<sweep dims>, plane, axis)
          worker (str) (<sweep dims>): host:pid that computed the point
attrs     schema, spec (JSON), fingerprint, params_file, params_sha256, base_options (JSON),
          paper_window, steady_window [s], critical_speeds (JSON, when rpm is swept), code_version"""


class _Table:
    """All metrics of all points, flat along the point index, plus the ``done`` mask."""

    def __init__(self, n_points: int):
        self.n = n_points
        self.done = np.zeros(n_points, dtype=bool)
        self.data = {}
        for name, (extra, dtype, _u, _l) in RUN_METRICS.items():
            shape = (n_points, 2) + ((2, 2) if extra else ())
            if dtype == "str":
                self.data[name] = np.full(shape, "", dtype=object)
            elif dtype == "i8":
                self.data[name] = np.full(shape, -1, dtype=np.int64)
            else:
                self.data[name] = np.full(shape, np.nan)
        for name in REDUCTIONS:
            self.data[name] = np.full((n_points, 2, 2), np.nan)
        for name in POINT_VARS:
            self.data[name] = np.full(n_points, "", dtype=object)

    def put(self, index: int, record: dict, *, done: bool = True) -> None:
        for name, value in record.items():
            self.data[name][index] = value
        self.done[index] = done

    def put_task_error(self, indices, message: str) -> None:
        for i in indices:
            self.data["status"][i] = "task_error"
            self.data["error"][i] = message
            self.done[i] = False

    # -- conversion --------------------------------------------------------------------------------

    def flat_dataset(self, indices):
        """The rows ``indices`` as a Dataset along ``point`` (a store part file)."""
        import xarray as xr

        idx = np.asarray(sorted(indices), dtype=np.int64)
        data = {"index": ("point", idx)}
        for name, arr in self.data.items():
            data[name] = (_flat_dims(name), _netcdf_values(arr[idx]))
        return xr.Dataset(data, coords={"blocks": BLOCKS, "plane": PLANES, "axis": AXES})

    def load_flat(self, ds) -> int:
        idx = np.asarray(ds["index"].values, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= self.n):
            raise InputError("store part holds point indices outside this sweep")
        for name in self.data:
            self.data[name][idx] = _from_netcdf(ds[name].values, self.data[name].dtype)
        self.done[idx] = True
        return int(idx.size)

    def grid_dataset(self, resolved: ResolvedSweep, attrs: dict):
        """The whole table in the grid layout (:data:`DATASET_LAYOUT`)."""
        import xarray as xr

        dims, shape = resolved.dims, resolved.shape
        coords = {"blocks": BLOCKS, "plane": PLANES, "axis": AXES}
        for name, values in resolved.grid.items():
            coords[name] = (name, np.asarray(values), {"units": _units_of(name)})
        data = {}
        if resolved.spec.n_draws:
            coords["draw"] = np.arange(resolved.spec.n_draws)
            for name, values in resolved.draws.items():
                data[name] = ("draw", values, {"units": _units_of(name),
                                               "distribution": resolved.spec.random[name].to_text()})
        data["done"] = (dims, self.done.reshape(shape))
        for name, arr in self.data.items():
            extra = _flat_dims(name)[1:]
            values = _netcdf_values(arr).reshape(shape + arr.shape[1:])
            if name in RUN_METRICS:
                _e, _d, units, long_name = RUN_METRICS[name]
            elif name in POINT_VARS:
                units, long_name = "", POINT_VARS[name]
            else:
                units, long_name = "1", REDUCTIONS[name][1]
            var_attrs = {"long_name": long_name}
            if units:
                var_attrs["units"] = units
            data[name] = (dims + extra, values, var_attrs)
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def load_grid(self, ds, resolved: ResolvedSweep) -> int:
        for name in self.data:
            self.data[name][...] = _from_netcdf(np.asarray(ds[name].values), self.data[name].dtype).reshape(self.data[name].shape)
        self.done[...] = np.asarray(ds["done"].values, dtype=bool).reshape(-1)
        return int(self.done.sum())


def _flat_dims(name: str) -> tuple:
    if name in RUN_METRICS:
        return ("point", "blocks") + RUN_METRICS[name][0]
    if name in POINT_VARS:
        return ("point",)
    return ("point", "plane", "axis")


def _units_of(name: str) -> str:
    if name == "rpm":
        return "r/min"
    return ""


def _netcdf_values(arr: np.ndarray) -> np.ndarray:
    return arr.astype(str) if arr.dtype == object else arr


def _from_netcdf(values: np.ndarray, dtype) -> np.ndarray:
    if dtype == object:
        return np.asarray(values).astype(str).astype(object)
    return np.asarray(values, dtype=dtype)


class SweepStore:
    """Incremental, resumable netCDF store of a sweep.

    Layout: the consolidated file ``path`` (the result Dataset, :data:`DATASET_LAYOUT`) and a folder
    ``path + ".parts"`` of part files ``part-*.nc``, each the points finished since the last flush
    (flat along ``point``).  Every file is written atomically (temporary file, then rename), so a crash at
    any moment leaves complete files only; a part whose points are already in the consolidated file is
    harmless (the values are the same).  :meth:`consolidate` rewrites ``path`` with everything and removes
    the parts.  Each file carries the sweep's fingerprint; a store of another sweep is refused.

    Why netCDF and not Zarr: the client is the only writer (workers send metrics back), the data are
    small (~1 kB per point), and netCDF gives one portable file users already read; atomic part files
    make the journal crash-safe with the project's one atomic-write helper, which Zarr's local store
    does not guarantee (it writes chunk files in place in zarr 3).
    """

    def __init__(self, path, resolved: ResolvedSweep, table: _Table, attrs: dict, *, overwrite: bool = False,
                 protected=()):
        self.path = Path(path)
        self.parts = self.path.with_name(self.path.name + ".parts")
        self.resolved = resolved
        self.table = table
        self.attrs = attrs
        self.fingerprint = attrs["fingerprint"]
        self.protected = set(protected)
        self._pending: set[int] = set()
        self._n_parts = 0
        self.reused = 0
        if self.path.resolve() in self.protected:
            raise InputError(f"{self.path}: refusing to overwrite an input file; choose another store")
        if self.path.is_dir():
            raise InputError(f"{self.path}: is a directory; the store is a netCDF file (e.g. sweep.nc)")
        from amb_validate._atomic import output_dir

        output_dir(self.path.parent if str(self.path.parent) else ".")  # created if missing, like --out
        if overwrite:
            self._remove_all()
        self.reused = self._load()

    def _remove_all(self):
        if self.path.exists():
            self._check_is_store(self.path)
            self.path.unlink()
        if self.parts.is_dir():
            for f in self.parts.iterdir():
                f.unlink()
            self.parts.rmdir()

    @staticmethod
    def _open(path):
        import xarray as xr

        check_store_file(path)
        try:
            with xr.open_dataset(path) as ds:
                return ds.load()
        except Exception as exc:  # noqa: BLE001  whatever the netCDF library says, one line
            reason = " ".join(str(exc).split(". ")[0].split())[:200]  # xarray appends install hints: not ours
            raise InputError(f"{path}: cannot read as a sweep store ({type(exc).__name__}: {reason})") from None

    def _check_is_store(self, path):
        ds = self._open(path)
        if ds.attrs.get("schema") != SCHEMA:
            raise InputError(f"{path}: exists and is not a sweep store (schema {ds.attrs.get('schema')!r}); "
                             "choose another store file")
        return ds

    def _load(self) -> int:
        if self.path.exists():
            ds = self._check_is_store(self.path)
            self._check_fingerprint(ds, self.path)
            self.table.load_grid(ds, self.resolved)
        if self.parts.is_dir():
            for f in sorted(self.parts.iterdir()):
                if f.name.startswith(".") and f.name.endswith(".tmp"):
                    f.unlink()  # an atomic write that a crash interrupted: never a complete file
                elif f.name.startswith("part-") and f.suffix == ".nc":
                    ds = self._open(f)
                    self._check_fingerprint(ds, f)
                    self.table.load_flat(ds)
                    self._n_parts += 1
        return int(self.table.done.sum())

    def _check_fingerprint(self, ds, path):
        if ds.attrs.get("fingerprint") != self.fingerprint:
            theirs = json.loads(ds.attrs.get("spec", "{}"))
            ours = self.resolved.spec.to_dict()
            diff = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
            what = f"spec differs in {', '.join(diff)}" if diff else "parameter values differ"
            raise InputError(f"{path}: the store holds another sweep ({what}); use another --store, or "
                             "--overwrite to discard it")

    def add(self, indices) -> None:
        self._pending.update(int(i) for i in indices)

    def flush(self) -> None:
        """Write the points finished since the last flush as one part file (atomically)."""
        done = sorted(i for i in self._pending if self.table.done[i])
        if not done:
            self._pending.clear()
            return
        self.parts.mkdir(exist_ok=True)
        ds = self.table.flat_dataset(done)
        ds.attrs.update({"schema": SCHEMA + "/part", "fingerprint": self.fingerprint})
        name = f"part-{_time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:8]}.nc"
        write_netcdf_atomic(ds, self.parts / name, protected=self.protected)
        self._pending.clear()
        self._n_parts += 1

    def consolidate(self) -> Path:
        """Rewrite the consolidated file with every finished point, then remove the part files.  A sweep
        that finished no point (a scheduler that cannot be reached, an interrupt at once) leaves no store."""
        self.flush()
        if not self.table.done.any() and not self.path.exists():
            with contextlib.suppress(OSError):
                self.parts.rmdir()
            return self.path
        ds = self.table.grid_dataset(self.resolved, self.attrs)
        write_netcdf_atomic(ds, self.path, protected=self.protected)
        if self.parts.is_dir():
            for f in self.parts.iterdir():
                if f.name.startswith("part-"):
                    f.unlink()
            with contextlib.suppress(OSError):
                self.parts.rmdir()
        self._n_parts = 0
        return self.path

    @property
    def n_parts(self) -> int:
        return self._n_parts


def _protected_inputs(params: Params, inputs) -> set:
    files = [Path(os.fspath(p)) for p in inputs if p]
    if params.source_file:
        files.append(Path(params.source_file))
    return {f.resolve() for f in files}


def check_output_folder(directory, inputs, *, store=None) -> None:
    """InputError (:func:`amb_validate._atomic.check_outputs`, the check every command makes) if the
    outputs in ``directory`` (sweep.png, sweep.json, report.html) or the ``store`` would replace one of the ``inputs``
    (also through symlinks and hard links), if ``directory`` holds an input (outputs never go next to
    one), if either lies in the installed package, or if ``store`` is a file that is not netCDF; the
    outputs are claimed for this run (one sweep at a time writes them)."""
    from amb_validate._atomic import check_outputs

    d = Path(os.fspath(directory))
    outputs = {"sweep.png": d / "sweep.png", "sweep.json": d / "sweep.json", "report.html": d / "report.html",
               "--store": store}
    into = {"--out": d, **({"the --store folder": Path(os.fspath(store)).parent} if store else {})}
    check_outputs(outputs, [p for p in inputs if p], overwrite=True, into=into)
    if store is not None:
        check_store_file(store)


#: how a netCDF file starts: classic / 64-bit offset (CDF\x01, CDF\x02, CDF\x05) or netCDF-4 (HDF5)
_NETCDF_MAGIC = (b"CDF\x01", b"CDF\x02", b"CDF\x05", b"\x89HDF\r\n\x1a\n")


def check_store_file(path) -> None:
    """InputError when ``path`` exists and is not a netCDF file (a sweep store is one): the user's file is
    never taken for, nor replaced by, a store."""
    p = Path(os.fspath(path))
    if not p.is_file():
        return
    try:
        with open(p, "rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise InputError(f"{p}: cannot read the sweep store ({exc.strerror})") from None
    if not head.startswith(_NETCDF_MAGIC):
        raise InputError(f"{p}: exists and is not a netCDF file, so not a sweep store; choose another --store")


def _check_not_in_input_folder(target: Path, protected: set) -> None:
    """Outputs never go next to an input file (not into the folder of the parameter or spec file), never
    replace one (symlinks, hard links) and never go into the installed package: the shared check,
    :func:`amb_validate._atomic.check_outputs`."""
    from amb_validate._atomic import check_outputs

    target = Path(os.fspath(target))
    check_outputs({target.name: target}, list(protected), overwrite=True, into={"the output folder": target.parent})
