"""A run folder a user can open: run.json (kind, seed, graindem version, input hash, the config
as given and the parameters used, state), result.json, CSV time series, VTU/PVD frames, PNG figures.

Every file is written to a temporary name and renamed into place, so a reader never sees half a
file. run.json says "state": "running" until the end, then "complete"; Ctrl-C leaves "incomplete"
(after the experiment's `on_interrupt` writers have saved what it had), an error "failed".
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

from graindem.calibrate.output import atomic_write, to_jsonable

__all__ = ["RunFolder", "input_hash"]


def input_hash(kind: str, config: dict, seed: int) -> str:
    """sha256 of what determines a run: kind, seed and the config (not where it was read from)."""
    body = {k: v for k, v in config.items() if not k.startswith("_")}
    text = json.dumps({"kind": kind, "seed": int(seed), "config": to_jsonable(body)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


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
        self._run["parameters"] = to_jsonable(parameters)
        self._write_run()

    def finish(self, result: dict) -> None:
        self.write_json("result.json", result)
        self._run["state"] = "complete"
        self._run["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self._write_run()

    def file(self, name: str) -> Path:
        return self.path / name

    def write_json(self, name: str, obj) -> None:
        text = json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n"
        atomic_write(self.file(name), lambda fh: fh.write(text))

    def write_csv(self, name: str, columns: dict) -> None:
        """columns: {header: sequence}, all of one length."""
        import pandas as pd

        text = pd.DataFrame(columns).to_csv(index=False, lineterminator="\n")
        atomic_write(self.file(name), lambda fh: fh.write(text))

    def write_figure(self, name: str, fig) -> None:
        import matplotlib.pyplot as plt

        atomic_write(self.file(name), lambda fh: fig.savefig(fh, format="png", dpi=120, bbox_inches="tight"), mode="wb")
        plt.close(fig)

    def write_checkpoint(self, name: str, sim) -> None:
        """The simulation's state (written atomically), to continue with gd.Simulation.load."""
        sim.save(self.file(name))

    def vtk_dir(self) -> Path:
        d = self.file("vtk")
        d.mkdir(exist_ok=True)
        return d
