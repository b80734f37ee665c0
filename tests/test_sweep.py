"""amb_validate.sweep: spec parsing, seeded draws, one point against direct simulate calls, the store
(resume after an interruption and after a hard crash), and dask.distributed against the serial engine
(bit-identical numbers, a worker killed mid-sweep)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from amb_validate.errors import InputError, ParameterError
from amb_validate.metrics import order_amplitudes
from amb_validate.model.params import load_params
from amb_validate.sim import simulate
from amb_validate.sweep import (
    RunSettings,
    SweepSpec,
    evaluate_point,
    lognormal,
    normal,
    open_sweep,
    parse_distribution,
    parse_values,
    run_sweep,
    uniform,
)

#: short runs keep the suite quick: 30 ms holds 3+ revolutions from 8 000 r/min up
T_END = 0.03
SPEEDS = [8000.0, 12000.0, 16000.0, 20000.0, 24000.0, 28000.0]
#: variables that legitimately differ between engines (timing, which process)
NOT_COMPARED = {"wall_time", "worker"}


def small_spec(**kw):
    base = dict(grid={"rpm": SPEEDS}, t_end=T_END, paper_window=(0.0, T_END), steady_window=(0.01, T_END))
    base.update(kw)
    return SweepSpec(**base)


def assert_same_numbers(a, b):
    """Every variable of two sweep Datasets equal bit for bit (NaN == NaN), timing and worker aside."""
    assert set(a.data_vars) == set(b.data_vars)
    for name in a.data_vars:
        if name in NOT_COMPARED:
            continue
        x, y = np.asarray(a[name].values), np.asarray(b[name].values)
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            assert np.array_equal(x.astype(str), y.astype(str)), name


@pytest.fixture(scope="module")
def serial_result():
    """The reference: the small speed sweep computed serially in this process."""
    return run_sweep(small_spec(), engine="serial", progress=False)


# ---------------------------------------------------------------------------------------------------
# spec and draws
# ---------------------------------------------------------------------------------------------------


def test_grid_values_text_forms():
    assert parse_values("2000:30000:40") == list(np.linspace(2000, 30000, 40))
    assert parse_values("1,2.5, 3") == ["1", "2.5", "3"]
    assert parse_values({"start": 1, "stop": 2, "num": 3}) == [1.0, 1.5, 2.0]
    assert parse_values([True, False]) == [True, False]
    with pytest.raises(ParameterError, match="NUM"):
        parse_values("1:2:2.5")


def test_distribution_text_and_table_forms():
    assert parse_distribution("uniform:0.06:0.15") == uniform(0.06, 0.15)
    assert parse_distribution({"dist": "lognormal", "median": 0.12, "sigma": 0.3}) == lognormal(0.12, 0.3)
    for bad, match in (("normal:1:0", "standard deviation"), ("uniform:2:1", "low must be below"),
                       ("uniform:a:1", "numbers"), ("beta:1:2", "not a distribution|unknown distribution")):
        with pytest.raises(ParameterError, match=match):
            parse_distribution(bad)


def test_distribution_inverse_cdfs_closed_form():
    u = np.array([0.025, 0.5, 0.975])
    assert np.allclose(uniform(1.0, 3.0).ppf(u), [1.05, 2.0, 2.95])
    assert np.allclose(normal(10.0, 2.0).ppf(u), [10 - 1.959964 * 2, 10.0, 10 + 1.959964 * 2], rtol=1e-6)
    assert np.allclose(lognormal(0.12, 0.3).ppf(u), 0.12 * np.exp(0.3 * np.array([-1.959964, 0, 1.959964])))


def test_unknown_or_unsweepable_variables_are_named():
    params = load_params()
    with pytest.raises(ParameterError, match="rotor has no field 'nope'"):
        small_spec(fixed={"rotor__nope": 1.0}).resolve(params)
    with pytest.raises(ParameterError, match="only scalar fields"):
        small_spec(fixed={"rotor__gravity": 1.0}).resolve(params)
    with pytest.raises(ParameterError, match="model options take values"):
        small_spec(random={"options__holes_rotate": "uniform:0:1"}, n_draws=2)
    with pytest.raises(ParameterError, match="real-valued"):
        small_spec(random={"blocks__blocks_per_end": "uniform:2:6"}, n_draws=2).resolve(params)
    with pytest.raises(ParameterError, match="both grid and random"):
        small_spec(random={"rpm": "uniform:1000:2000"}, n_draws=2)
    with pytest.raises(ParameterError, match="no draws"):
        small_spec(random={"rotor__mass": "uniform:1:2"}).resolve(params)
    with pytest.raises(ParameterError, match="not a valid bool"):
        small_spec(grid={"options__holes_rotate": ["yes"]}).resolve(params)


def test_draws_are_seeded_and_independent_of_the_order_given():
    a = small_spec(random={"rotor__block_half_span": "uniform:0.06:0.15", "blocks__contact_damping": "normal:0.12:0.01"},
                   n_draws=16, seed=3).draws()
    b = small_spec(random={"blocks__contact_damping": "normal:0.12:0.01", "rotor__block_half_span": "uniform:0.06:0.15"},
                   n_draws=16, seed=3).draws()
    c = small_spec(random={"rotor__block_half_span": "uniform:0.06:0.15", "blocks__contact_damping": "normal:0.12:0.01"},
                   n_draws=16, seed=4).draws()
    for name in a:
        assert np.array_equal(a[name], b[name])
        assert not np.array_equal(a[name], c[name])
    assert np.all((a["rotor__block_half_span"] >= 0.06) & (a["rotor__block_half_span"] <= 0.15))


@pytest.mark.parametrize("n", [1, 7, 64])
def test_latin_hypercube_hits_every_stratum_once(n):
    spec = small_spec(random={"rotor__block_half_span": "uniform:0.06:0.15", "blocks__pitch_radius": "uniform:0.02:0.03"},
                      n_draws=n, seed=11, sampling="lhs")
    for name, (lo, hi) in (("rotor__block_half_span", (0.06, 0.15)), ("blocks__pitch_radius", (0.02, 0.03))):
        strata = np.floor((spec.draws()[name] - lo) / (hi - lo) * n).astype(int)
        assert sorted(strata) == list(range(n))


def test_points_cross_grid_and_draws_in_c_order():
    spec = small_spec(grid={"rpm": [9000.0, 11000.0], "options__holes_rotate": ["true", "false"]},
                      random={"rotor__block_half_span": "uniform:0.06:0.15"}, n_draws=3, seed=1,
                      fixed={"blocks__contact_damping": 0.2})
    r = spec.resolve(load_params())
    assert r.dims == ("rpm", "options__holes_rotate", "draw") and r.shape == (2, 2, 3) and r.n_points == 12
    p = r.point(7)  # (1, 0, 1)
    assert p["rpm"] == 11000.0 and p["options__holes_rotate"] is True
    assert p["rotor__block_half_span"] == r.draws["rotor__block_half_span"][1]
    assert p["blocks__contact_damping"] == 0.2


def test_the_fingerprint_sees_values_not_spellings():
    params = load_params()
    a = small_spec(grid={"rpm": "8000:12000:2"}, fixed={"blocks__contact_damping": "0.2"}).resolve(params)
    b = small_spec(grid={"rpm": [8000, 12000.0]}, fixed={"blocks__contact_damping": 0.2}).resolve(params)
    c = small_spec(grid={"rpm": [8000, 12000.0]}, fixed={"blocks__contact_damping": 0.21}).resolve(params)
    d = small_spec(grid={"rpm": [8000, 12000.0]}, fixed={"blocks__contact_damping": 0.2},
                   options={"holes_rotate": False}).resolve(params)
    assert a.fingerprint() == b.fingerprint()
    assert len({b.fingerprint(), c.fingerprint(), d.fingerprint()}) == 3


def test_spec_toml_round_trip(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(textwrap.dedent("""
        t_end = 0.05
        draws = 4
        seed = 2
        sampling = "lhs"
        [grid]
        rpm = "2000:30000:3"
        [random]
        rotor__block_half_span = { dist = "uniform", low = 0.06, high = 0.15 }
        [fixed]
        blocks__contact_damping = 0.2
        [options]
        holes_rotate = false
        """))
    spec = SweepSpec.from_toml(path)
    assert spec.grid["rpm"] == (2000.0, 16000.0, 30000.0) and spec.n_draws == 4 and spec.options == {"holes_rotate": False}
    assert SweepSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    path.write_text("t_ned = 0.1\n")
    with pytest.raises(ParameterError, match="unknown key.*t_ned"):
        SweepSpec.from_toml(path)


# ---------------------------------------------------------------------------------------------------
# one point
# ---------------------------------------------------------------------------------------------------


def test_point_metrics_equal_direct_simulate_calls():
    """Two implementations agreeing: the worker's metrics against p-p computed here with numpy from
    the same simulate() calls (same numbers bit for bit, since the runs are deterministic)."""
    params = load_params()
    settings = RunSettings(t_end=T_END, sample_rate=50_000.0, rtol=1e-6, atol=1e-10, paper_window=(0.0, T_END),
                           steady_window=(0.01, T_END))
    rec = evaluate_point(params, {"rpm": 12000.0, "rotor__block_half_span": 0.1}, settings)
    p = params.replace(rotor__block_half_span=0.1)
    ptp = {}
    for k, blocks in enumerate((True, False)):
        run = simulate(p, rpm=12000.0, t_end=T_END, blocks=blocks, progress=False)
        x = run.displacement  # (time, plane, axis)
        steady = run.time >= 0.01 - 1e-12
        assert np.array_equal(rec["ptp_paper"][k], np.ptp(x, axis=0))
        assert np.array_equal(rec["ptp_steady"][k], np.ptp(x[steady], axis=0))
        assert rec["steps"][k] == run.stats["steps"] and rec["impacts"][k] == run.stats["impacts"]
        ptp[blocks] = np.ptp(x, axis=0)
        # the 1X of the public metrics function on the same window
        orders = order_amplitudes(run.to_dataset(), window=(0.01, T_END), orders=(1,))
        assert np.array_equal(rec["amplitude_1x"][k], orders["amplitude"].values[0])
        assert np.array_equal(rec["phase_1x"][k], orders["phase"].values[0])
    assert np.array_equal(rec["reduction_ptp_paper"], 1.0 - ptp[True] / ptp[False])
    assert rec["status"] == ["ok", "ok"] and rec["error"] == ["", ""]
    assert np.all(np.isfinite(rec["amplitude_1x"]))


def test_a_failing_point_is_recorded_not_raised():
    settings = RunSettings(t_end=T_END, sample_rate=50_000.0, rtol=1e-6, atol=1e-10, paper_window=(0.0, T_END),
                           steady_window=(0.01, T_END))
    # 3 blocks per end with the 4 hole angles per end of the parameter file: the run with blocks
    # cannot be set up (an error of the point, whatever layer reports it); the run without blocks can
    rec = evaluate_point(load_params(), {"rpm": 12000.0, "blocks__blocks_per_end": 3}, settings)
    assert rec["status"][0] in ("parameter_error", "error") and rec["error"][0]
    assert np.all(np.isnan(rec["ptp_paper"][0])) and np.all(np.isnan(rec["reduction_ptp_paper"]))


def test_simulate_options_pass_through_and_unknown_ones_are_refused():
    spec = small_spec(grid={"rpm": [12000.0]}, simulate_options={"max_steps": 50})
    res = run_sweep(spec, engine="serial", progress=False).to_dataset()
    assert list(res["status"].values[0]) == ["solver_error", "solver_error"]  # 50 steps are too few
    assert "too many steps (50)" in res["error"].values[0, 0]
    with pytest.raises(ParameterError, match="simulate_options t_ed"):
        small_spec(simulate_options={"t_ed": 1.0}).resolve(load_params())
    with pytest.raises(ParameterError, match="simulate_options rpm"):  # the sweep sets it itself
        small_spec(simulate_options={"rpm": 1.0}).resolve(load_params())


def test_failed_points_do_not_stop_a_sweep():
    spec = small_spec(grid={"rpm": [12000.0], "blocks__blocks_per_end": [3, 4]})
    res = run_sweep(spec, engine="serial", progress=False)
    status = res.to_dataset()["status"].values
    assert status[0, 0, 0] in ("parameter_error", "error") and list(status[0, 1]) == ["ok", "ok"]
    assert bool(res.to_dataset()["done"].all()) and res.stats["failed"] == 1


# ---------------------------------------------------------------------------------------------------
# store: resume, crash safety, refusal
# ---------------------------------------------------------------------------------------------------


def test_interrupted_sweep_resumes_without_recomputing(tmp_path, serial_result):
    store = tmp_path / "new" / "sweep.nc"  # the store's folder is created

    def interrupt(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(small_spec(), engine="serial", store=store, callback=interrupt, progress=False)
    assert int(open_sweep(store).to_dataset()["done"].sum()) == 2  # what finished was written
    again = run_sweep(small_spec(), engine="serial", store=store, progress=False)
    assert again.stats["reused"] == 2 and again.stats["computed"] == len(SPEEDS) - 2
    assert_same_numbers(again.to_dataset(), serial_result.to_dataset())
    third = run_sweep(small_spec(), engine="serial", store=store, progress=False)
    assert third.stats["computed"] == 0 and third.stats["reused"] == len(SPEEDS)


def test_a_hard_crash_keeps_every_flushed_point(tmp_path, serial_result):
    """The process dies without cleaning up (os._exit: no finally, no consolidation): the part files
    written so far are complete (atomic) and the rerun takes them up."""
    store = tmp_path / "sweep.nc"
    code = textwrap.dedent(f"""
        import os
        from amb_validate.sweep import SweepSpec, run_sweep
        spec = SweepSpec(grid={{"rpm": {SPEEDS!r}}}, t_end={T_END}, paper_window=(0.0, {T_END}), steady_window=(0.01, {T_END}))
        def die(done, total):
            if done == 3:
                os._exit(17)
        run_sweep(spec, engine="serial", store={str(store)!r}, flush_seconds=0.0, callback=die, progress=False)
        """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 17, proc.stderr
    parts = store.with_name(store.name + ".parts")
    assert not store.exists() and len(list(parts.glob("part-*.nc"))) == 3  # one per finished task
    again = run_sweep(small_spec(), engine="serial", store=store, progress=False)
    # the callback runs after the flush of the same task, so all 3 finished points were on disk
    assert again.stats["reused"] == 3 and again.stats["computed"] == len(SPEEDS) - 3
    assert_same_numbers(again.to_dataset(), serial_result.to_dataset())
    assert store.exists() and not parts.exists()  # consolidated


def test_a_store_of_another_sweep_is_refused(tmp_path):
    store = tmp_path / "sweep.nc"
    run_sweep(small_spec(grid={"rpm": [12000.0]}), engine="serial", store=store, progress=False)
    with pytest.raises(InputError, match="another sweep.*grid"):
        run_sweep(small_spec(grid={"rpm": [13000.0]}), engine="serial", store=store, progress=False)
    res = run_sweep(small_spec(grid={"rpm": [13000.0]}), engine="serial", store=store, overwrite=True, progress=False)
    assert res.stats["computed"] == 1
    other = tmp_path / "other.nc"
    res.to_dataset().drop_attrs().to_netcdf(other)
    with pytest.raises(InputError, match="not a sweep store"):
        run_sweep(small_spec(grid={"rpm": [13000.0]}), engine="serial", store=other, progress=False)


def test_the_store_never_goes_into_the_parameter_files_folder(tmp_path):
    params_dir = tmp_path / "params"
    params_dir.mkdir()
    src = Path(load_params().source_file)
    (params_dir / "mine.toml").write_bytes(src.read_bytes())
    spec = small_spec(grid={"rpm": [12000.0]}, params_file=str(params_dir / "mine.toml"))
    with pytest.raises(InputError, match="the output folder holds an input .*mine.toml"):
        run_sweep(spec, engine="serial", store=params_dir / "sweep.nc", progress=False)
    assert list(params_dir.iterdir()) == [params_dir / "mine.toml"]


def test_result_object_save_open_repr(tmp_path, serial_result):
    path = serial_result.save(tmp_path / "copy.nc")
    back = open_sweep(path)
    assert_same_numbers(back.to_dataset(), serial_result.to_dataset())
    text = repr(serial_result)
    assert text.startswith("<SweepResult rpm[6]") and "6/6 points done" in text and len(text) < 200
    assert "<table>" in serial_result._repr_html_()
    summary = json.loads(serial_result.to_json())
    assert [row["rpm"] for row in summary["by_rpm"]] == SPEEDS
    assert summary["critical_speeds"]["damped_rpm"]  # the map spans the rigid-body critical speeds
    written = serial_result.write_outputs(tmp_path / "out")
    assert written["png"].stat().st_size > 10_000 and json.loads(written["json"].read_text())["done"] == 6


# ---------------------------------------------------------------------------------------------------
# dask.distributed
# ---------------------------------------------------------------------------------------------------

distributed = pytest.importorskip("distributed")


def test_embedded_local_cluster_gives_the_serial_numbers_bit_for_bit(serial_result):
    """The default engine (an embedded LocalCluster, 2 worker processes) against the serial engine:
    the same simulate() calls in other processes give identical floats (deterministic kernels, same
    compiled code), so equality is exact, not a tolerance."""
    res = run_sweep(small_spec(), engine="dask", workers=2, points_per_task=2, progress=False)
    assert res.stats["engine"] == "dask" and res.stats["workers"] == 2 and res.stats["computed"] == len(SPEEDS)
    assert_same_numbers(res.to_dataset(), serial_result.to_dataset())
    workers = set(res.to_dataset()["worker"].values)
    assert workers and all(w.rsplit(":", 1)[-1] != str(os.getpid()) for w in workers)  # other processes


class _CountProcessing(distributed.diagnostics.plugin.SchedulerPlugin):
    """Records, per task key, the workers it was sent to, in order (a retried task is sent twice)."""

    name = "amb-test-count-processing"

    def __init__(self):
        self.sent_to = {}

    async def start(self, scheduler):
        self.scheduler = scheduler

    def transition(self, key, start, finish, *args, **kwargs):
        if finish == "processing":
            ws = self.scheduler.tasks[key].processing_on
            self.sent_to.setdefault(key, []).append(ws.address if ws is not None else None)


@pytest.fixture(scope="module")
def local_client():
    import dask

    with dask.config.set({"distributed.nanny.pre-spawn-environ.NUMBA_NUM_THREADS": 1}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=50)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_a_killed_worker_costs_only_its_task(local_client, tmp_path):
    # 16 points so that work is left in flight however late the client sees the first results
    spec = small_spec(grid={"rpm": list(np.linspace(6000.0, 28000.0, 16))})
    reference = run_sweep(spec, engine="serial", progress=False)
    client = local_client
    client.register_plugin(_CountProcessing())
    pids = client.run(os.getpid)
    killed = {}

    def kill_a_busy_worker(done, total):
        if killed or done == total:
            return
        busy = {addr: keys for addr, keys in client.processing().items() if keys}
        if not busy:  # the client is behind: the tasks left have finished already; try at the next one
            return
        addr = sorted(busy)[0]
        os.kill(pids[addr], signal.SIGKILL)
        killed.update(addr=addr, pid=pids[addr], in_flight=len(busy[addr]), done=done)

    store = tmp_path / "sweep.nc"
    res = run_sweep(spec, client=client, points_per_task=1, store=store, callback=kill_a_busy_worker, progress=False)
    assert killed, "no worker was killed"
    sent_to = client.run_on_scheduler(lambda dask_scheduler: dict(dask_scheduler.plugins[_CountProcessing.name].sent_to))
    retried = {k: w for k, w in sent_to.items() if len(w) > 1}
    # only the dead worker's tasks ran again: those it was running or holding, and results it had
    # finished that the client had not fetched yet (lost with its memory)
    assert retried and all(w[0] == killed["addr"] and killed["addr"] not in w[1:] for w in retried.values())
    assert len(sent_to) == 16 and len(retried) < 16
    assert res.stats["computed"] == 16 and res.stats["task_errors"] == 0, (res.stats, killed)  # every point arrived once
    assert_same_numbers(res.to_dataset(), reference.to_dataset())
    assert_same_numbers(open_sweep(store).to_dataset(), reference.to_dataset())
    assert killed["pid"] not in client.run(os.getpid).values()  # it really died (the nanny restarts one)


# ---------------------------------------------------------------------------------------------------
# The engine by size (issue 14 E)
# ---------------------------------------------------------------------------------------------------


def test_auto_engine_is_serial_below_the_documented_size_and_dask_above():
    """Reference: the documented rule (SERIAL_BELOW_POINTS, docs/sweeps.md) — serial below it, dask from
    it on and whenever a scheduler, a client or a worker count says where to run."""
    from amb_validate.sweep.engines import SERIAL_BELOW_POINTS, choose_engine

    n = SERIAL_BELOW_POINTS
    assert choose_engine("auto", n - 1)[0] == "serial" and "--engine dask" in choose_engine("auto", n - 1)[1]
    assert choose_engine("auto", n)[0] == "dask"
    assert choose_engine("auto", 1, scheduler="tcp://h:8786")[0] == "dask"
    assert choose_engine("auto", 1, workers=2)[0] == "dask"
    assert choose_engine("dask", 1) == ("dask", "") and choose_engine("serial", 10**6) == ("serial", "")
    from amb_validate.sweep import run_sweep as rs
    import inspect

    assert inspect.signature(rs).parameters["engine"].default == "auto"


def test_a_small_sweep_runs_serially_by_default_and_says_so(monkeypatch):
    import amb_validate.sweep.run as run_module

    def no_cluster(*args, **kwargs):
        raise AssertionError("a small sweep must not start a dask cluster")

    monkeypatch.setattr(run_module, "_DaskEngine", no_cluster)
    res = run_sweep(small_spec(grid={"rpm": [12000.0]}), progress=False)
    assert res.stats["engine"] == "serial" and "fewer than the" in res.stats["engine_reason"]


def test_the_local_cluster_has_no_dashboard_unless_asked():
    """Reference: the scheduler's HTTP server itself — /status (the dashboard) answers only when asked,
    and the server never takes dask's default port 8787 unasked ("Port 8787 is already in use")."""
    import urllib.error
    import urllib.request

    from amb_validate.sweep.engines import dashboard_settings
    from distributed import LocalCluster

    def status(settings):
        with LocalCluster(n_workers=1, processes=False, threads_per_worker=1, **settings) as cluster:
            port = cluster.scheduler.http_server.port
            try:
                return port, urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=10).status
            except urllib.error.HTTPError as exc:
                return port, exc.code

    port, code = status(dashboard_settings(None))
    assert code == 404 and port != 8787
    assert status(dashboard_settings(":0"))[1] == 200
