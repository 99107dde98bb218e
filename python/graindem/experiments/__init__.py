"""Virtual lab tests (paper sections 2.5.2, 2.6 and 3.3): angle of repose, uniaxial
compression and drop-weight impact, and the roller mill they calibrate for (section 4.3),
each driven by a TOML config with units.

`run_experiment` is the one entry point; `graindem run KIND CONFIG.toml` calls it.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["KINDS", "check_experiment", "run_experiment"]

# kind -> module under graindem.experiments holding `run(config, seed, folder, progress)` and `check(config)`
KINDS = {"repose": "repose", "compression": "compression", "drop_weight": "drop_weight",
         "roller_mill": "roller_mill"}


def _module(kind: str):
    """The name of an experiment kind and the module that runs it."""
    import importlib

    name = KINDS.get(str(kind).replace("-", "_"))
    if name is None:
        raise ValueError(f"kind = {kind!r}: allowed are {', '.join(KINDS)}")
    return name, importlib.import_module(f"graindem.experiments.{name}")


def check_experiment(kind: str, config) -> None:
    """Refuse a config as `run_experiment` would before it simulates (the same ValueError, naming
    the field), without running anything: the parse of every section the run reads."""
    from graindem.experiments.config import load_config

    _module(kind)[1].check(load_config(config))


def run_experiment(kind: str, config, seed: int = 0, out_dir=None, progress: bool = False) -> dict:
    """Run one virtual experiment and return its result as a JSON-serialisable dict.

    kind: "repose" | "compression" | "drop_weight" | "roller_mill" ("drop-weight",
        "roller-mill" are accepted too).
    config: a dict (parsed TOML; quantities may be strings with units, "6.35 mm") or the path
        of a TOML file. The key "quick" (true, or a scale in (0, 1]) makes a small fast run.
    seed: any integer; it sets the packing, orientations and sampled fracture energies.
    out_dir: if given, a run folder is written there (parameters used, seed, graindem version,
        input hash, result.json, CSV time series, VTU/PVD, PNG figures; for repose the piles'
        end state, end_state.ckpt); an interrupted run leaves the folder marked incomplete.
    progress: show a bar on a terminal, periodic lines in a log.

    Results:
      repose: angle_deg (mean over the piles), angles_deg, angle_uncertainty_deg,
        mass_upper_kg, mass_lower_kg, time_to_rest_s, n_grains (and the mass balance).
      compression: peak_force_N, fracture_energy_mJ, fracture_displacement_mm,
        curve ([displacement_mm, force_N] pairs) and, with an experimental curve, the comparison.
      drop_weight: impacts_to_fracture (per grain, None if unbroken), breakage_probability
        (over impact number), impact_energy_J_per_kg (Eq 13-14), absorbed_J_per_kg.
      roller_mill: feed and product size distributions (feed_passing, product_passing at
        sieves_mm; product_d50_mm), broken_fraction, roll forces, drive_energy_J,
        specific_energy_kWh_per_t, and the mass balance (product, fines, hold-up).

    Raises ValueError naming the field on a bad config and graindem.SimulationError when the
    engine stops a run as unstable.
    """
    from graindem.experiments.config import load_config
    from graindem.experiments.runfolder import RunFolder

    name, module = _module(kind)
    raw = load_config(config)
    folder = RunFolder(Path(out_dir), kind=name, config=raw, seed=seed) if out_dir is not None else None
    if folder is None:
        return module.run(raw, seed=seed, folder=None, progress=progress)
    with folder:
        result = module.run(raw, seed=seed, folder=folder, progress=progress)
        folder.finish(result)
    return result
