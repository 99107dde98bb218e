"""A run folder a user can open: run.json (kind, seed, graindem version, input hash, the config
as given and the parameters used, state), result.json, CSV time series, VTU/PVD frames, PNG figures.

Every file is written to a temporary name and renamed into place, so a reader never sees half a
file. run.json says "state": "running" until the end, then "complete"; Ctrl-C leaves "incomplete"
(after the experiment's `on_interrupt` writers have saved what it had), an error "failed".
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["RunFolder", "input_hash", "jsonable"]


def jsonable(obj):
    """numpy scalars/arrays to Python, non-finite floats to None (JSON has no NaN or inf)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(dataclasses.asdict(obj))
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def input_hash(kind: str, config: dict, seed: int) -> str:
    """sha256 of what determines a run: kind, seed and the config (not where it was read from)."""
    body = {k: v for k, v in config.items() if not k.startswith("_")}
    text = json.dumps({"kind": kind, "seed": int(seed), "config": jsonable(body)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class RunFolder:
    """Context manager around one run; `finish(result)` marks it complete."""

    def __init__(self, path, kind: str, config: dict, seed: int):
        import graindem

        self.path = Path(path)
        self.on_interrupt: list = []
        self._run = {
            "kind": kind, "seed": int(seed), "graindem_version": graindem.__version__,
            "input_hash": input_hash(kind, config, seed), "config_file": config.get("_source"),
            "config": {k: v for k, v in config.items() if not k.startswith("_")},
            "parameters": None, "state": "running", "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }

    def __enter__(self) -> "RunFolder":
        self.path.mkdir(parents=True, exist_ok=True)
        self._write_run()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            return False
        if issubclass(exc_type, KeyboardInterrupt):
            for save in self.on_interrupt:
                save()
            self._run["state"] = "incomplete"
            self._run["reason"] = "interrupted (Ctrl-C): time series and frames hold the run up to then"
        else:
            self._run["state"] = "failed"
            self._run["reason"] = f"{exc_type.__name__}: {exc}"
        self._write_run()
        return False

    def _write_run(self) -> None:
        self.write_json("run.json", self._run)

    def record_parameters(self, parameters: dict) -> None:
        """The resolved parameters (SI) the run actually used."""
        self._run["parameters"] = jsonable(parameters)
        self._write_run()

    def finish(self, result: dict) -> None:
        self.write_json("result.json", result)
        self._run["state"] = "complete"
        self._run["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self._write_run()

    def file(self, name: str) -> Path:
        return self.path / name

    def write_json(self, name: str, obj) -> None:
        text = json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n"
        _atomic_write(self.file(name), lambda fh: fh.write(text.encode()))

    def write_csv(self, name: str, columns: dict) -> None:
        """columns: {header: sequence}, all of one length."""
        import pandas as pd

        text = pd.DataFrame(columns).to_csv(index=False, lineterminator="\n")
        _atomic_write(self.file(name), lambda fh: fh.write(text.encode()))

    def write_figure(self, name: str, fig) -> None:
        import matplotlib.pyplot as plt

        _atomic_write(self.file(name), lambda fh: fig.savefig(fh, format="png", dpi=120, bbox_inches="tight"))
        plt.close(fig)

    def vtk_dir(self) -> Path:
        d = self.file("vtk")
        d.mkdir(exist_ok=True)
        return d
