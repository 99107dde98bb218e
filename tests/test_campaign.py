"""Campaigns on a 2-worker local dask cluster and on an existing scheduler: results, failures,
resume after SIGKILL, run keys, the cores the last runs take."""
import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cloudpickle
import pytest

import graindem as gd
from graindem.campaign import RunSpec, RunStore, dask_client, run_campaign, run_key
from graindem.core_share import ENV as CORE_SHARE_ENV
from graindem.core_share import CoreShare, current_share
from graindem.experiments.running import run_until, setup_output

RADIUS = 0.002


def drop(kind, params, seed):
    """A wheat sphere hitting an iron plate at 1 m/s; leaves a marker file per execution."""
    Path(params["markers"], f"{params['restitution']}-{seed}-{os.getpid()}-{time.monotonic_ns()}").touch()
    wheat = gd.Material("wheat", density=1300.0, shear_modulus=6.484e7, poisson=0.42)
    iron = gd.Material("iron", density=7500.0, shear_modulus=4.5e10, poisson=0.25)
    sim = gd.Simulation(gravity=(0, 0, 0), seed=seed)
    sim.set_interaction(wheat, iron, restitution=params["restitution"], friction=0.4)
    # an overlap of params["overlap"] at the start is what an unstable run looks like to the engine
    sim.add_sphere(center=(0, 0, RADIUS - params.get("overlap", 0.0)), radius=RADIUS, material=wheat,
                   velocity=(0, 0, -1.0))
    sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=iron)
    sim.run(duration=1e-3)
    return {"rebound_speed": float(sim.velocities()[0, 2])}


cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def client():
    with dask_client(n_workers=2) as c:
        yield c


def markers(folder) -> list[str]:
    return sorted(p.name for p in Path(folder).iterdir())


def test_runs_give_the_engine_restitution_and_an_unstable_run_is_stored_failed(client, tmp_path):
    (tmp_path / "m").mkdir()
    es = [0.2, 0.35, 0.5, 0.65, 0.8, 0.95]
    specs = [RunSpec("drop", {"restitution": e, "markers": str(tmp_path / "m")}, 1) for e in es]
    specs.insert(3, RunSpec("drop", {"restitution": 0.5, "overlap": 0.75 * RADIUS, "markers": str(tmp_path / "m")}))
    with RunStore(tmp_path / "runs.sqlite") as store:
        records = run_campaign(specs, store, runner=drop, client=client, progress=False,
                               log_path=tmp_path / "campaign.log")
    assert [r.kind for r in records] == ["drop"] * 7 and not any(r.cached for r in records)
    bad = records.pop(3)
    assert bad.status == "failed" and bad.error_type == "SimulationError" and "overlap" in bad.error
    assert bad.result is None
    # an isolated impact rebounds at the coefficient of restitution times the impact speed
    for e, rec in zip(es, records):
        assert rec.status == "done"
        assert rec.result["rebound_speed"] == pytest.approx(e, rel=0.02)
    with sqlite3.connect(tmp_path / "runs.sqlite") as db:
        assert dict(db.execute("SELECT status, COUNT(*) FROM runs GROUP BY status")) == {"done": 6, "failed": 1}
    log = (tmp_path / "campaign.log").read_text()
    assert "7 runs, 0 already in runs.sqlite, 7 to run" in log
    assert "7/7 (100.0 %)" in log and "0 running, 1 failed" in log and "left" in log
    assert "FAILED SimulationError" in log


def test_asking_twice_costs_nothing(client, tmp_path):
    (tmp_path / "m").mkdir()
    spec = RunSpec("drop", {"restitution": 0.4, "markers": str(tmp_path / "m")}, 3)
    with RunStore(tmp_path / "runs.sqlite") as store:
        first = run_campaign([spec, spec], store, runner=drop, client=client, progress=False)
        n = len(markers(tmp_path / "m"))
        again = run_campaign([spec], store, runner=drop, client=None, progress=False)   # no cluster needed
    assert n == 1 and len(markers(tmp_path / "m")) == 1
    assert again[0].cached and again[0].result == first[0].result == first[1].result


def share_probe(kind, params, seed):
    """The share of the cores this run's worker is given; with `wait`, until it is all of them."""
    first = last = current_share(min_interval=0.0)
    deadline = time.monotonic() + 60
    while params["wait"] and last != params["cores"] and time.monotonic() < deadline:
        time.sleep(0.02)
        last = current_share(min_interval=0.0)
    return {"first": first, "last": last}


def test_a_stage_s_last_run_takes_the_cores_the_other_left(client, tmp_path):
    cores = os.cpu_count()
    specs = [RunSpec("probe", {"wait": w, "cores": cores}, 0) for w in (True, False)]
    with RunStore(tmp_path / "runs.sqlite") as store:
        slow, quick = run_campaign(specs, store, runner=share_probe, client=client, progress=False)
    # Two runs on the two workers: half the cores each; once the quick one is done, all of them
    # for the other.
    assert quick.result["first"] == slow.result["first"] == max(1, cores // 2)
    assert slow.result["last"] == cores


def test_cores_are_shared_evenly_and_a_run_on_every_core_follows_its_share(monkeypatch):
    share = CoreShare(8, 4)
    try:
        assert [share.spread(n) for n in (8, 3, 2, 1, 0)] == [1, 2, 4, 8, 8]
        share.spread(2)
        monkeypatch.setenv(CORE_SHARE_ENV, str(share.path))
        wheat = gd.Material("wheat", density=1300.0, shear_modulus=6.484e7, poisson=0.42)
        sims = {}
        for threads in (0, 1):      # every core it may use, or one thread as asked
            sims[threads] = sim = gd.Simulation(seed=0)
            sim.add_sphere(center=(0, 0, 0), radius=RADIUS, material=wheat)
            setup_output(sim, {"threads": threads, "vtk_interval": 0.0}, None)
            run_until(sim, 4 * sim.dt, 2 * sim.dt)
        assert (sims[0].threads, sims[1].threads) == (4, 1)
        share.spread(1)
        time.sleep(0.3)             # the share is read at most every 0.25 s
        for sim in sims.values():
            run_until(sim, 4 * sim.dt, 2 * sim.dt)
        assert (sims[0].threads, sims[1].threads) == (8, 1)
    finally:
        share.remove()
    with pytest.raises(ValueError, match=r"cores = 0 must be an integer >= 1"):
        CoreShare(0, 1)


def test_key_covers_every_input():
    base = run_key("repose", {"a": 1, "b": {"c": 2}}, 0, "0.1.0")
    assert base == run_key("repose", {"b": {"c": 2}, "a": 1}, 0, "0.1.0")   # order of the fields does not matter
    assert len({base, run_key("compression", {"a": 1, "b": {"c": 2}}, 0, "0.1.0"),
                run_key("repose", {"a": 1, "b": {"c": 3}}, 0, "0.1.0"),
                run_key("repose", {"a": 1, "b": {"c": 2}}, 1, "0.1.0"),
                run_key("repose", {"a": 1, "b": {"c": 2}}, 0, "0.2.0")}) == 5


def test_bad_spec_names_the_field():
    with pytest.raises(ValueError, match=r"run seed = 1.5 must be an integer"):
        RunSpec("drop", {}, 1.5)


CAMPAIGN_SCRIPT = """
import sys, time
sys.path.insert(0, {tests!r})
from test_campaign import drop
from graindem.campaign import RunSpec, RunStore, run_campaign

def slow_drop(kind, params, seed):
    time.sleep(0.4)          # long enough that a kill lands in the middle of the campaign
    return drop(kind, params, seed)

if __name__ == "__main__":
    specs = [RunSpec("drop", {{"restitution": round(0.2 + 0.05 * i, 2), "markers": {markers!r}}}, 0) for i in range(14)]
    with RunStore({store!r}) as store:
        run_campaign(specs, store, runner=slow_drop, n_workers=2, progress=False)
"""


def count_done(store_path) -> int:
    if not Path(store_path).exists():
        return 0
    with sqlite3.connect(store_path, timeout=10) as db:
        try:
            return db.execute("SELECT COUNT(*) FROM runs WHERE status = 'done'").fetchone()[0]
        except sqlite3.OperationalError:   # table not created yet
            return 0


def test_killed_campaign_resumes_without_repeating_finished_runs(tmp_path):
    markers_dir, store_path = tmp_path / "m", tmp_path / "runs.sqlite"
    markers_dir.mkdir()
    script = tmp_path / "campaign.py"
    script.write_text(textwrap.dedent(CAMPAIGN_SCRIPT.format(tests=str(Path(__file__).parent),
                                                             markers=str(markers_dir), store=str(store_path))))
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    deadline = time.monotonic() + 120
    while count_done(store_path) < 4 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)    # the client, the scheduler and the workers, mid-campaign
    proc.wait()
    with RunStore(store_path) as store:
        before = {r.params["restitution"] for r in store.records()}
    assert 4 <= len(before) < 14, "the kill must land in the middle of the campaign"

    subprocess.run([sys.executable, str(script)], check=True, timeout=180)
    with RunStore(store_path) as store:
        after = store.records()
    assert len(after) == 14 and all(r.ok for r in after)
    executions: dict[str, int] = {}
    for name in markers(markers_dir):
        e = name.split("-")[0]
        executions[e] = executions.get(e, 0) + 1
    assert set(executions) == {str(r.params["restitution"]) for r in after}
    for e in before:
        assert executions[str(e)] == 1, f"finished run restitution={e} ran again after the resume"

    n = len(markers(markers_dir))
    subprocess.run([sys.executable, str(script)], check=True, timeout=180)
    assert len(markers(markers_dir)) == n     # a third pass has nothing to run


def _scheduler_address(path: Path, deadline: float) -> str:
    """The address in a scheduler file, once the scheduler has written it whole (the file shows
    up before its contents: read at once, it was sometimes empty)."""
    while True:
        try:
            return json.loads(path.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def test_campaign_on_an_existing_scheduler(tmp_path):
    # A scheduler and two single-threaded workers started as a user would on a cluster, in
    # their own processes; the campaign only gets the address (graindem study --scheduler).
    (tmp_path / "m").mkdir()
    sched_file = tmp_path / "scheduler.json"
    # the runner is this module's: scheduler and workers must import it, as they would graindem
    tests = str(Path(__file__).parent)
    env = {**os.environ, "RAYON_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join([tests, os.environ.get("PYTHONPATH", "")])}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        address = _scheduler_address(sched_file, deadline=time.monotonic() + 60)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                       "--nworkers", "2", "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        specs = [RunSpec("drop", {"restitution": e, "markers": str(tmp_path / "m")}, 0) for e in (0.3, 0.6, 0.9)]
        with RunStore(tmp_path / "runs.sqlite") as store:
            records = run_campaign(specs, store, runner=drop, scheduler=address, progress=False)
        assert [r.status for r in records] == ["done"] * 3
        for e, rec in zip((0.3, 0.6, 0.9), records):
            assert rec.result["rebound_speed"] == pytest.approx(e, rel=0.02)
        assert all(r.worker for r in records)
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
