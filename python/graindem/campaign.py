"""Campaigns of many simulation runs as tasks on dask.distributed, with a SQLite run store.

A run is (kind, parameters, seed). Its key hashes those and the graindem version, so the
store answers any run it has seen: an interrupted campaign resumes where it stopped and asking
for the same run twice costs nothing. A run whose code raises (an unstable engine, a bad
config) is stored with its error and the campaign goes on; since the engine is deterministic,
rerunning it would fail the same way. A task that never returned (worker or machine lost) is
not stored, so the next resume tries it again.
"""
from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from graindem.calibrate.output import to_jsonable
from graindem.core_share import ENV as CORE_SHARE_ENV
from graindem.core_share import CoreShare
from graindem.progress import Progress

__all__ = ["RunSpec", "RunRecord", "RunStore", "run_key", "dask_client", "run_campaign", "graindem_version"]

STORE_NAME = "runs.sqlite"


def graindem_version() -> str:
    from graindem import __version__

    return __version__


def _canonical(obj) -> str:
    return json.dumps(to_jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def run_key(kind: str, params: dict, seed: int, version: str | None = None) -> str:
    """sha256 of the complete inputs of a run: kind, parameters, seed and graindem version."""
    text = _canonical({"kind": kind, "params": params, "seed": int(seed),
                       "version": version or graindem_version()})
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class RunSpec:
    kind: str
    params: dict
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.kind, str) or not self.kind:
            raise ValueError(f"run kind = {self.kind!r} must be a non-empty string")
        if not isinstance(self.params, dict):
            raise ValueError(f"run params = {self.params!r} must be a dict")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ValueError(f"run seed = {self.seed!r} must be an integer")

    @property
    def key(self) -> str:
        return run_key(self.kind, self.params, self.seed)


@dataclass
class RunRecord:
    key: str
    kind: str
    params: dict
    seed: int
    version: str
    status: str                 # "done" or "failed"
    result: dict | None
    error: str | None           # "ExceptionType: message" of a failed run
    error_type: str | None
    wall_s: float
    finished_at: float          # unix time
    worker: str = ""
    cached: bool = field(default=False, compare=False)   # answered from the store, not run now

    @property
    def ok(self) -> bool:
        return self.status == "done"


_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY, kind TEXT NOT NULL, params TEXT NOT NULL, seed INTEGER NOT NULL,
    version TEXT NOT NULL, status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    result TEXT, error TEXT, error_type TEXT, wall_s REAL NOT NULL, finished_at REAL NOT NULL,
    worker TEXT NOT NULL DEFAULT ''
)"""
_COLUMNS = ("key", "kind", "params", "seed", "version", "status", "result", "error", "error_type", "wall_s",
            "finished_at", "worker")


class RunStore:
    """SQLite file of finished runs; one transaction per run, so a kill never leaves half a record."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # isolation_level=None: autocommit; each INSERT is its own atomic transaction
        self._db = sqlite3.connect(self.path, isolation_level=None, timeout=30.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(_SCHEMA)

    def close(self) -> None:
        self._db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @staticmethod
    def _record(row) -> RunRecord:
        d = dict(zip(_COLUMNS, row))
        d["params"] = json.loads(d["params"])
        d["result"] = json.loads(d["result"]) if d["result"] is not None else None
        return RunRecord(**d, cached=True)

    def get(self, key: str) -> RunRecord | None:
        row = self._db.execute(f"SELECT {', '.join(_COLUMNS)} FROM runs WHERE key = ?", (key,)).fetchone()
        return self._record(row) if row else None

    def put(self, rec: RunRecord) -> None:
        values = (rec.key, rec.kind, _canonical(rec.params), rec.seed, rec.version, rec.status,
                  None if rec.result is None else _canonical(rec.result), rec.error, rec.error_type,
                  rec.wall_s, rec.finished_at, rec.worker)
        self._db.execute(f"INSERT OR REPLACE INTO runs ({', '.join(_COLUMNS)}) VALUES "
                         f"({', '.join('?' * len(_COLUMNS))})", values)

    def records(self, kind: str | None = None) -> list[RunRecord]:
        query = f"SELECT {', '.join(_COLUMNS)} FROM runs" + (" WHERE kind = ?" if kind else "")
        return [self._record(r) for r in self._db.execute(query + " ORDER BY finished_at", (kind,) if kind else ())]

    def counts(self) -> dict[str, int]:
        return dict(self._db.execute("SELECT status, COUNT(*) FROM runs GROUP BY status").fetchall())


def _default_runner(kind, params, seed):
    from graindem.experiments import run_experiment

    return run_experiment(kind, params, seed=seed)


def execute(runner, kind: str, params: dict, seed: int) -> dict:
    """One run on a worker. Errors the run raises come back as data, so they can be stored."""
    import socket

    start = time.perf_counter()
    out = {"worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        result = (runner or _default_runner)(kind, params, seed)
        if not isinstance(result, dict):
            raise TypeError(f"a run must return a dict, {kind!r} returned {type(result).__name__}")
        # checked here so a result that cannot be stored fails this run, not the campaign
        out.update(status="done", result=to_jsonable(result), error=None, error_type=None)
        _canonical(out["result"])
    except Exception as exc:  # noqa: BLE001  (any failure of one run is that run's outcome)
        out.update(status="failed", result=None, error=f"{type(exc).__name__}: {exc}", error_type=type(exc).__name__)
    out["wall_s"] = time.perf_counter() - start
    return out


@contextmanager
def dask_client(scheduler: str | None = None, n_workers: int | None = None):
    """A client of the scheduler at `scheduler` (e.g. tcp://host:8786), or of a LocalCluster
    with one single-threaded worker process per core (n_workers, default os.cpu_count()), whose
    runs share the cores among them: a stage's last runs take those the finished ones left.
    Workers of an existing scheduler should be started the same way: `dask worker --nthreads 1`
    with RAYON_NUM_THREADS set to the cores each worker may use."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    n = n_workers or os.cpu_count() or 1
    if int(n) != n or n < 1:
        raise ValueError(f"n_workers = {n_workers!r} must be a positive integer")
    # One thread per worker: runs hold the GIL while building scenes. Each engine gets its share
    # of the cores (RAYON_NUM_THREADS, read when a worker first runs the engine): two workers
    # whose engines each spread over all cores oversubscribe them, ~10 % slower (measured).
    # The share grows as a stage's last runs leave cores idle (CoreShare, read between chunks).
    cores = os.cpu_count() or 1
    cores_each = max(1, cores // int(n))
    share = CoreShare(cores, cores_each)
    try:
        with LocalCluster(n_workers=int(n), threads_per_worker=1, processes=True, dashboard_address=None,
                          env={"RAYON_NUM_THREADS": str(cores_each), CORE_SHARE_ENV: str(share.path)}) as cluster, \
                Client(cluster) as client:
            client.graindem_core_share = share
            yield client
    finally:
        share.remove()


def _log_stream(path):
    if path is None:
        return None
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return open(path, "a", encoding="utf-8", buffering=1)


def run_campaign(specs, store: RunStore, *, runner=None, scheduler: str | None = None,
                 n_workers: int | None = None, client=None, progress: bool = True, log_path=None,
                 label: str = "campaign") -> list[RunRecord]:
    """Run every spec not already in `store`; return one record per spec, in order.

    runner(kind, params, seed) -> dict does one run (default: graindem.experiments.run_experiment);
    it is pickled to the workers. `client` reuses an open dask client, else one is made from
    `scheduler`/`n_workers` (see dask_client). Progress (done/running/failed, time left) goes to
    stderr as a bar on a terminal, and as plain lines to `log_path`.
    """
    specs = [s if isinstance(s, RunSpec) else RunSpec(*s) for s in specs]
    version = graindem_version()
    keys = [run_key(s.kind, s.params, s.seed, version) for s in specs]
    known = {k: store.get(k) for k in set(keys)}
    todo = {k: s for k, s in zip(keys, specs) if known[k] is None}
    log = _log_stream(log_path)
    try:
        if log:
            log.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {label}: {len(set(keys))} runs, "
                      f"{len(set(keys)) - len(todo)} already in {store.path.name}, {len(todo)} to run\n")
        if todo:
            if client is None:
                with dask_client(scheduler, n_workers) as own:
                    _submit_all(own, todo, store, runner, version, progress, log, label, known)
            else:
                _submit_all(client, todo, store, runner, version, progress, log, label, known)
    finally:
        if log:
            log.close()
    missing = [k for k in keys if known.get(k) is None]
    if missing:
        raise RuntimeError(f"{label}: {len(set(missing))} runs did not return (workers lost); they are not "
                           f"stored: run the campaign again to retry them")
    return [known[k] for k in keys]


def _submit_all(client, todo: dict, store: RunStore, runner, version, progress, log, label, known) -> None:
    from dask.distributed import as_completed

    slots = max(sum(client.nthreads().values()), 1)
    # The cores of a local cluster, spread over the runs going (set before they start).
    share = getattr(client, "graindem_core_share", None)
    if share is not None:
        share.spread(min(len(todo), slots))
    futures = {client.submit(execute, runner, s.kind, s.params, s.seed, key=f"graindem-run-{k}", pure=False): k
               for k, s in todo.items()}
    bars = [Progress(len(todo), label)] if progress else []
    if log:
        bars.append(Progress(len(todo), label, stream=log, log_interval=0.0))
    done = failed = lost = 0
    for future in as_completed(futures):
        key = futures[future]
        spec = todo[key]
        try:
            out = future.result()
        except Exception as exc:  # noqa: BLE001  (the task did not return: not the run's own outcome)
            lost += 1
            if log:
                log.write(f"{label}: run {key[:12]} ({spec.kind}) lost: {type(exc).__name__}: {exc}\n")
            continue
        finally:
            future.release()
        rec = RunRecord(key, spec.kind, spec.params, spec.seed, version, out["status"], out["result"], out["error"],
                        out["error_type"], out["wall_s"], time.time(), out["worker"])
        store.put(rec)
        known[key] = rec
        done += 1
        failed += not rec.ok
        if log:
            status = "done" if rec.ok else f"FAILED {rec.error}"
            log.write(f"{label}: run {key[:12]} ({spec.kind}, seed {spec.seed}) {status} in {rec.wall_s:.1f} s\n")
        running = min(len(todo) - done - lost, slots)
        if share is not None and running:
            share.spread(running)
        for bar in bars:
            bar.update(done + lost, f"{running} running, {failed} failed" + (f", {lost} lost" if lost else ""))
    for bar in bars:
        bar.close()
    if failed and progress:
        print(f"{label}: {failed} of {len(todo)} runs failed; their errors are in {store.path}", file=sys.stderr)
