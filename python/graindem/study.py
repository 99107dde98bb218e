"""`graindem study STUDY.toml`: lab data to calibrated, validated parameters and a report.

Stages, in order (each runnable alone with --only; one whose inputs are unchanged is skipped):
  lab          reduce the lab data (graindem calibrate on the study's lab folder)
  doe          Box-Behnken campaign of virtual repose runs over the grain-grain parameters
  rsm          quadratic response surface and ANOVA of the simulated angles
  solve        the grain-grain parameters that give the measured angle
  verify       replicate repose runs at the solution against the measured angle
  tavares      breakage parameters: fracture energy per class, size effect, damage, t10
  compression  virtual compression tests against the experimental figures
  mill         roller milling with the calibrated wheat: product sizes, roll forces, energy
  report       report.html, report.json and PNG figures

Each stage writes stages/<name>.json under the output folder with the hash of its inputs (its
config sections, the hashes of the stages it reads, quick mode, graindem version).

Before the first stage starts, the study refuses a table or key of the study file that no stage
reads (TABLES), and whatever a stage of this invocation would refuse of the file (with the [quick]
overrides in quick mode): its settings, against their rows of graindem.study_settings.SETTINGS, the
design's lists, and the config each campaign's runs would get, which the experiments check without
running.
"""
from __future__ import annotations

import contextlib
import copy
import difflib
import hashlib
import json
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from graindem.calibrate.output import to_jsonable, write_csv, write_json
from graindem.campaign import STORE_NAME, RunSpec, RunStore, dask_client, graindem_version, run_campaign
from graindem.study_settings import SETTINGS

__all__ = ["STAGES", "StudyContext", "load_study_file", "check_study_file", "run_study_file", "add_parser"]


@dataclass
class StudyContext:
    path: Path                      # the study TOML
    config: dict
    out: Path
    quick: bool = False
    scheduler: str | None = None
    n_workers: int | None = None
    runner: object = None           # runner(kind, params, seed) -> dict; default graindem.experiments
    progress: bool = True
    plan: tuple[str, ...] = ()      # the stages this invocation runs, in order
    running: Stage | None = None    # the stage now running: it reads only the settings it declares
    results: dict = field(default_factory=dict)    # stage -> its stored record
    resources: contextlib.ExitStack = field(default_factory=contextlib.ExitStack)
    _client: object = None

    def client(self):
        """One dask client for every campaign of the study, started when the first one needs it."""
        if self._client is None:
            self._client = self.resources.enter_context(dask_client(self.scheduler, self.n_workers))
        return self._client

    @property
    def folder(self) -> Path:
        return self.path.parent

    def section(self, name: str) -> dict:
        """A config table with the [quick] overrides of that table applied in quick mode."""
        base = copy.deepcopy(self._table(self.config, name, name))
        if self.quick:
            _merge(base, self._overrides(name))
        return base

    def _overrides(self, name: str) -> dict:
        """The [quick] overrides of table `name`."""
        return self._table(self._table(self.config, "quick", "quick"), name, f"[quick] {name}")

    def _table(self, parent: dict, name: str, where: str) -> dict:
        table = parent.get(name, {})
        if not isinstance(table, dict):
            raise ValueError(f"{self.path}: {where} = {table!r}; allowed: a table")
        return table

    def value(self, name: str):
        """The setting `name` ("section.key") of the study file, checked against its row of
        graindem.study_settings.SETTINGS, with the [quick] overrides in quick mode."""
        if self.running is not None and name not in self.running.reads:
            raise RuntimeError(f"stage {self.running.name} reads {name} without declaring it in STAGES, "
                               "so the checks before the study starts would pass it by")
        setting = SETTINGS[name]
        try:
            return setting.read(self.path, self.section(setting.section))
        except ValueError as exc:
            if self.quick and setting.key in self._overrides(setting.section):
                raise ValueError(f"{exc} (the value of [quick] {setting.section}.{setting.key})") from None
            raise

    @property
    def seed(self) -> int:
        return self.value("study.seed")

    def lab_folder(self) -> Path:
        return self.folder / self.value("study.lab")

    def stage_result(self, name: str) -> dict:
        if name not in self.results:
            raise ValueError(f"stage {name!r} has not been run in {self.out}; run it first "
                             f"(graindem study {self.path} --only {name}) or run the whole study")
        return self.results[name]["result"]

    def campaign(self, specs, label: str):
        with RunStore(self.out / STORE_NAME) as store:
            todo = [s for s in specs if store.get(s.key) is None]
            return run_campaign(specs, store, runner=self.runner, client=self.client() if todo else None,
                                progress=self.progress,
                                log_path=self.out / "campaign.log", label=label)

    def experiment_config(self, kind: str, wheat_wheat: dict, wheat_wall: dict, breakage: dict | None = None) -> dict:
        """The config of one virtual test: the study's [<kind>] experiment table, its materials,
        the contact parameters and the wheat's breakage, if any."""
        cfg = copy.deepcopy(self._table(self.section(kind), "experiment", f"[{kind}] experiment"))
        wheat = dict(self.section("wheat"))
        if breakage is not None:
            wheat.update(breakage=True, tavares=breakage)
        cfg.update(wheat=wheat, wall=self.section("wall"),
                   contact={"wheat_wheat": wheat_wheat, "wheat_wall": wheat_wall})
        if self.quick:
            cfg.setdefault("quick", True)   # the experiment's own quick scale unless the study sets one
        return cfg


def _merge(base: dict, override: dict) -> dict:
    """base with override's values, nested tables merged key by key."""
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = copy.deepcopy(value)
    return base


def load_study_file(path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"study file {path} does not exist")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None


# ---------------------------------------------------------------- stages

def _lab(ctx: StudyContext) -> dict:
    from graindem.calibrate.study import run_study

    lab_dir = ctx.lab_folder()
    table = run_study(lab_dir, ctx.out / "lab")
    results = json.loads((ctx.out / "lab" / "results.json").read_text())
    contact = pd.DataFrame(results["contact_parameters"])
    overall = contact[contact.group == "overall"].set_index("parameter")
    # the lab logs' names -> the engine's contact fields
    names = {"restitution": "restitution", "static_friction": "friction", "rolling_friction": "rolling_friction"}
    wheat_wall = {field_: float(overall.loc[param, "mean"]) for param, field_ in names.items()}
    aor = results["angle_of_repose"]
    target = ctx.value("doe.target")
    return {"wheat_wall": wheat_wall, "contact_parameters": results["contact_parameters"],
            "measured_angle": {"mean_deg": aor["mean_deg"], "sd_deg": aor["sd_deg"], "n": aor["n"],
                               "values_deg": aor["values_deg"], "image_deg": results["repose_image"]["angle_deg"]},
            "target_deg": float(aor["mean_deg"] if target == "lab" else target),
            "lab_folder": str(lab_dir), "lab_inputs_sha256": results["meta"]["inputs_sha256"],
            "reproduction": table.to_dict(orient="records"), "results_json": str(ctx.out / "lab" / "results.json")}


_DESIGN_FACTORS = ("restitution", "friction", "rolling_friction")   # of the wheat-wheat contact


def _is_range(r) -> bool:
    return (isinstance(r, list) and len(r) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                         and math.isfinite(x) for x in r) and r[0] < r[1])


# [doe] key -> what each of its 3 entries must be, whether they must differ, and what is allowed
_DESIGN_LISTS = {
    "factors": (lambda f: f in _DESIGN_FACTORS, True,
                "restitution, friction and rolling_friction (of the wheat-wheat contact), each once"),
    "labels": (lambda lab: isinstance(lab, str) and lab != "", True, "3 different names"),
    "ranges": (_is_range, False, "3 [low, high] pairs of finite numbers, low < high"),
}


def _design(ctx: StudyContext) -> tuple[pd.DataFrame, list[str], dict]:
    from graindem.calibrate.doe import box_behnken

    doe = ctx.section("doe")
    for key, (entry_ok, distinct, allowed) in _DESIGN_LISTS.items():
        v = doe.get(key)
        ok = isinstance(v, list) and len(v) == 3 and all(entry_ok(x) for x in v)
        if not ok or (distinct and len(set(v)) < 3):
            raise ValueError(f"{ctx.path}: [doe] {key} = {v!r}; allowed: a list of {allowed}")
    ranges = {lab: tuple(map(float, r)) for lab, r in zip(doe["labels"], doe["ranges"])}
    design = box_behnken(ranges, center=ctx.value("doe.center"))
    return design, doe["labels"], ranges


def _wheat_wheat(ctx: StudyContext, point: dict) -> dict:
    """Factor values (by label) -> the wheat-wheat contact table."""
    doe = ctx.section("doe")
    return {f: float(point[lab]) for f, lab in zip(doe["factors"], doe["labels"])}


def _design_configs(ctx: StudyContext, design: pd.DataFrame, wheat_wall: dict) -> list[dict]:
    """The repose config of each design run."""
    return [ctx.experiment_config("repose", _wheat_wheat(ctx, row), wheat_wall) for _, row in design.iterrows()]


def _doe(ctx: StudyContext) -> dict:
    design, labels, _ = _design(ctx)
    base = ctx.seed
    configs = _design_configs(ctx, design, ctx.stage_result("lab")["wheat_wall"])
    # one seed per run: the centre replicates differ only by packing
    specs = [RunSpec("repose", cfg, base + int(run)) for cfg, run in zip(configs, design["run"])]
    records = ctx.campaign(specs, "doe")
    design["seed"] = [s.seed for s in specs]
    design["run_key"] = [r.key for r in records]
    design["status"] = [r.status for r in records]
    design["error"] = [r.error for r in records]
    design["angle_deg"] = [r.result["angle_deg"] if r.ok else np.nan for r in records]
    design["angle_uncertainty_deg"] = [r.result.get("angle_uncertainty_deg", np.nan) if r.ok else np.nan
                                       for r in records]
    design["wall_s"] = [r.wall_s for r in records]
    write_csv(ctx.out / "doe" / "design.csv", design)
    return {"design": design.to_dict(orient="records"), "labels": labels, "n_failed": int((design.status != "done").sum())}


def _surface(ctx: StudyContext):
    from graindem.calibrate.rsm import fit_response_surface

    _, labels, ranges = _design(ctx)
    design = pd.DataFrame(ctx.stage_result("doe")["design"])
    ok = design[design.status == "done"]
    if len(ok) < 11:
        raise ValueError(f"only {len(ok)} of {len(design)} design runs finished (11 are needed for a quadratic "
                         f"surface with residual degrees of freedom); errors: {sorted(set(design.error.dropna()))}")
    return fit_response_surface(ok, "angle_deg", labels, ranges=ranges), labels


def equation(fit, labels) -> str:
    """The fitted surface in actual units, as an equation."""
    terms = [f"{fit.coefficients_actual['Intercept']:.5g}"]
    for name, b in fit.coefficients_actual.items():
        if name != "Intercept":
            terms.append(f"{'-' if b < 0 else '+'} {abs(b):.5g}·{name.replace(':', '·')}")
    return f"{fit.response} = " + " ".join(terms)


def _rsm(ctx: StudyContext) -> dict:
    fit, labels = _surface(ctx)
    write_csv(ctx.out / "rsm" / "anova.csv", fit.anova.rename_axis("source"), index=True)
    return {"equation": equation(fit, labels), "coefficients_actual": fit.coefficients_actual.to_dict(),
            "coefficients_coded": fit.coefficients_coded.to_dict(), "anova": fit.anova.rename_axis("source"),
            "r2": fit.r2, "adj_r2": fit.adj_r2, "pred_r2": fit.pred_r2, "ranges": fit.ranges}


def _closest_reachable(fit, target: float) -> float:
    """The reachable response nearest an unreachable target (the surface's extreme on that side)."""
    from scipy import optimize

    sign = 1.0 if target < fit.coefficients_coded["Intercept"] else -1.0
    k = len(fit.factors)
    best = min((optimize.minimize(lambda x: sign * fit._predict_coded(x), s, bounds=[(-1, 1)] * k)
                for s in [np.zeros(k), *np.eye(k), *-np.eye(k)]), key=lambda r: r.fun)
    return float(sign * best.fun)


def _solve(ctx: StudyContext) -> dict:
    from graindem.calibrate.rsm import TargetOutsideDesignError

    fit, labels = _surface(ctx)
    target = ctx.stage_result("lab")["target_deg"]
    confidence = ctx.value("doe.confidence")
    try:
        sol = fit.solve(target, confidence=confidence)
        why = (f"the surface reaches the measured {target:.3f} deg; of the points that give it, the one "
               f"{sol.rule} ({sol.distance_coded:.3f} coded units from the centre)")
    except TargetOutsideDesignError as exc:
        reachable = _closest_reachable(fit, target)
        sol = fit.solve(reachable, confidence=confidence)
        why = (f"{exc}. The point chosen gives the nearest reachable angle, {reachable:.3f} deg, {sol.rule}; "
               "widen the design ranges to reach the target")
    # The runs take the solution to a few significant figures, as a user would write it down: its
    # last bits come from the optimiser and LAPACK and differ between machines, and a repose pile is
    # chaotic in its inputs, so the exact floats would give other verification piles on another machine.
    digits = ctx.value("doe.solution_digits")
    run_at = {lab: float(f"{v:.{digits}g}") for lab, v in sol.actual.items()}
    return {"target_deg": target, "parameters": sol.actual, "coded": sol.coded, "predicted_deg": sol.predicted,
            "prediction_interval_deg": sol.prediction_interval, "confidence": confidence, "why": why,
            "solution_digits": digits, "run_parameters": run_at,
            "run_predicted_deg": fit.prediction_interval(run_at, confidence)[0],
            "wheat_wheat": _wheat_wheat(ctx, run_at), "reachable_range_deg": sol.reachable_range}


def _verify(ctx: StudyContext) -> dict:
    sol = ctx.stage_result("solve")
    n = ctx.value("verification.replicates")
    offset = ctx.value("verification.seed_offset")
    cfg = ctx.experiment_config("repose", sol["wheat_wheat"], ctx.stage_result("lab")["wheat_wall"])
    records = ctx.campaign([RunSpec("repose", cfg, ctx.seed + offset + i) for i in range(n)], "verify")
    angles = np.array([r.result["angle_deg"] for r in records if r.ok])
    measured = ctx.stage_result("lab")["measured_angle"]
    mean = float(angles.mean()) if angles.size else float("nan")
    return {"replicates": [{"seed": r.seed, "status": r.status, "error": r.error, "run_key": r.key,
                            "angle_deg": r.result["angle_deg"] if r.ok else None} for r in records],
            "mean_deg": mean, "sd_deg": float(angles.std(ddof=1)) if angles.size > 1 else float("nan"),
            "measured_deg": measured["mean_deg"], "measured_sd_deg": measured["sd_deg"],
            "relative_error_percent": 100.0 * abs(mean - measured["mean_deg"]) / measured["mean_deg"],
            "predicted_deg": sol["predicted_deg"], "prediction_interval_deg": sol["prediction_interval_deg"]}


def _tavares(ctx: StudyContext) -> dict:
    import warnings

    from graindem.calibrate.fracture import IllConditionedWarning, fit_size_effect

    lab = json.loads(Path(ctx.stage_result("lab")["results_json"]).read_text())
    comp = lab["compression"]
    classes = pd.DataFrame(comp["lognormal_fits"])
    # refit only to catch the conditioning warnings the calibration silences for these synthetic classes
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        size = fit_size_effect(classes["centre_mm"].to_numpy() * 1e-3, classes["e50"].to_numpy())
    sigma = float(np.average(classes["sigma"], weights=comp["class_weights"]))
    params = {"e_inf": f"{size.e_inf} J/kg", "d0": f"{size.d0} m", "phi": size.phi, "sigma": sigma,
              "gamma": lab["damage"]["gamma"], "a": ctx.value("tavares.a"), "b": ctx.value("tavares.b")}
    return {"classes": classes, "class_weights": comp["class_weights"], "weighted_e50": comp["weighted_e50"],
            "size_effect": {"e_inf_J_per_kg": size.e_inf, "d0_m": size.d0, "phi": size.phi, "r2": size.r2,
                            "stderr": size.stderr, "condition_number": size.condition_number,
                            "warnings": [str(w.message) for w in caught] + list(size.warnings)},
            "damage": {"gamma": lab["damage"]["gamma"], "rmse": lab["damage"]["rmse"]},
            "t10": {"a": params["a"], "b": params["b"], "source": ctx.value("tavares.t10_source")},
            "engine_parameters": params}


def _experimental_curve(ctx: StudyContext) -> pd.DataFrame:
    """The lab curve of the grain named in [compression] experimental_grain (mm, N)."""
    grains = pd.read_csv(ctx.out / "lab" / "synthetic" / "compression_grains.csv")
    name = ctx.value("compression.experimental_grain")
    if name == "median":
        order = grains["fracture_work"].sort_values().index
        name = grains.loc[order[len(order) // 2], "grain"]
    _refuse_unknown_grain(ctx, name, grains["grain"])
    from graindem.calibrate.study import load_study
    from graindem.lab import compression

    lab = load_study(ctx.stage_result("lab")["lab_folder"])
    curves = compression.read_table(lab.path("synthetic", "compression_curves"), compression.CURVE_COLUMNS)
    c = curves[curves.grain == name]
    g = grains[grains.grain == name].iloc[0]
    upto = c["displacement"] <= g["fracture_displacement"]
    return pd.DataFrame({"grain": name, "displacement_mm": c.loc[upto, "displacement"] * 1e3,
                         "force_N": c.loc[upto, "force"]})


def _refuse_unknown_grain(ctx: StudyContext, name: str, grains: pd.Series) -> None:
    if name not in set(grains):
        raise ValueError(f"{ctx.path}: [compression] experimental_grain = {name!r}; allowed: 'median' or one of "
                         f"{', '.join(map(str, grains[:5]))}, ...")


def curve_agreement(sim_mm, sim_n, exp_mm, exp_n) -> dict:
    """RMSE and R² of a simulated force curve against an experimental one, on the experiment's
    displacements inside the range both cover."""
    sim_mm, sim_n = np.asarray(sim_mm, float), np.asarray(sim_n, float)
    exp_mm, exp_n = np.asarray(exp_mm, float), np.asarray(exp_n, float)
    inside = (exp_mm >= sim_mm.min()) & (exp_mm <= sim_mm.max())
    if inside.sum() < 3:
        return {"rmse_N": None, "r2": None, "n_points": int(inside.sum())}
    pred = np.interp(exp_mm[inside], sim_mm, sim_n)
    y = exp_n[inside]
    rmse = float(np.sqrt(np.mean((pred - y) ** 2)))
    r2 = float(1.0 - np.sum((y - pred) ** 2) / np.sum((y - y.mean()) ** 2))
    return {"rmse_N": rmse, "r2": r2, "n_points": int(inside.sum())}


def _compression(ctx: StudyContext) -> dict:
    from graindem.calibrate.study import load_study

    n = ctx.value("compression.replicates")
    breakage = ctx.stage_result("tavares")["engine_parameters"]
    cfg = ctx.experiment_config("compression", ctx.stage_result("solve")["wheat_wheat"],
                                ctx.stage_result("lab")["wheat_wall"], breakage)
    records = ctx.campaign([RunSpec("compression", cfg, ctx.seed + i) for i in range(n)], "compression")
    ok = [r for r in records if r.ok]
    published = load_study(ctx.stage_result("lab")["lab_folder"]).published["compression"]
    exp = _experimental_curve(ctx)
    runs = []
    for r in records:
        row = {"seed": r.seed, "status": r.status, "error": r.error, "run_key": r.key}
        if r.ok:
            curve = np.asarray(r.result["curve"], dtype=float).reshape(-1, 2)
            row.update({k: r.result[k] for k in ("broken", "peak_force_N", "fracture_energy_mJ",
                                                 "fracture_displacement_mm")},
                       curve=curve, **curve_agreement(curve[:, 0], curve[:, 1], exp.displacement_mm, exp.force_N))
        runs.append(row)
    # A grain that did not break has no fracture peak: its largest force is where the loading
    # stopped, so the comparison with the experiment's fracture figures uses broken grains only.
    broken = [r for r in ok if r.result["broken"]]
    summary = {}
    for key, ref in (("peak_force_N", "experimental_peak_force_N"),
                     ("fracture_energy_mJ", "experimental_fracture_energy_mJ")):
        values = np.array([r.result[key] for r in broken], dtype=float)
        mean = float(values.mean()) if values.size else float("nan")
        summary[key] = {"simulated_mean": mean, "simulated_sd": float(values.std(ddof=1)) if values.size > 1 else None,
                        "experimental": published[ref],
                        "relative_error_percent": 100.0 * abs(mean - published[ref]) / published[ref]}
    unbroken = [r.result for r in ok if not r.result["broken"]]
    return {"runs": runs, "summary": summary, "broken": len(broken), "finished": len(ok),
            "unbroken": {"end_force_N": [u["peak_force_N"] for u in unbroken],
                         "fracture_energy_J_per_kg": [u["grain_fracture_energy_J_per_kg"] for u in unbroken]},
            "experimental_curve": exp.to_dict(orient="list")}


# What the study keeps of each milling run.
MILL_KEYS = ("grains_fed", "broken_fraction", "feed_d50_mm", "product_d50_mm", "product_d90_mm", "reduction_ratio",
             "fines_kg", "mean_force_fast_N", "peak_force_N", "specific_energy_kWh_per_t", "emptied", "stopped_by",
             "mass_balance_kg", "product_passing")


def _mill(ctx: StudyContext) -> dict:
    """Roller milling (section 4.3) with the calibrated wheat: the solved grain-grain contact,
    the lab's wheat-iron contact and the fitted Tavares parameters."""
    n = ctx.value("mill.replicates")
    breakage = ctx.stage_result("tavares")["engine_parameters"]
    cfg = ctx.experiment_config("mill", ctx.stage_result("solve")["wheat_wheat"],
                                ctx.stage_result("lab")["wheat_wall"], breakage)
    records = ctx.campaign([RunSpec("roller_mill", cfg, ctx.seed + i) for i in range(n)], "mill")
    runs = [{"seed": r.seed, "status": r.status, "error": r.error, "run_key": r.key,
             **({k: r.result.get(k) for k in MILL_KEYS} if r.ok else {})} for r in records]
    ok = [r.result for r in records if r.ok]
    summary = {}
    for key in ("broken_fraction", "product_d50_mm", "reduction_ratio", "specific_energy_kWh_per_t", "mean_force_fast_N"):
        values = np.array([x[key] for x in ok if x.get(key) is not None], dtype=float)
        summary[key] = {"mean": float(values.mean()) if values.size else None,
                        "sd": float(values.std(ddof=1)) if values.size > 1 else None, "n": int(values.size)}
    first = ok[0] if ok else {}
    return {"runs": runs, "summary": summary, "finished": len(ok),
            "completed": sum(1 for x in ok if x["emptied"]),   # a run the guard stopped is not emptied
            "sieves_mm": first.get("sieves_mm"), "feed_passing": first.get("feed_passing"),
            "settings": {k: first.get(k) for k in ("roll_surface_speed_fast_m_per_s", "roll_surface_speed_slow_m_per_s",
                                                   "nip_angle_mean_grain_deg", "time_step_s")}}


def _report(ctx: StudyContext) -> dict:
    from graindem.report import write_report

    return write_report(ctx)


# ---------------------------------------------------------------- checks before the first stage

# Stand-ins, in the checks before the study starts, for what a stage's runs take from the stages
# before it: the lab's wheat-wall contact, the solved wheat-wheat one, the fitted breakage. They
# are fixed values well inside what the experiments allow and no setting of the study file, so
# that they neither hide nor raise an error of the user's ([tavares] a and b, the breakage's
# settings, have the engine's own ranges in SETTINGS).
_STAND_IN_CONTACT = {"restitution": 0.5, "friction": 0.5, "rolling_friction": 0.05}
_STAND_IN_BREAKAGE = {"e_inf": "73.4 J/kg", "d0": "5.34 mm", "phi": 12.63, "sigma": 0.32, "gamma": 5.0,
                      "a": 0.5, "b": 0.1808}


def _check_runs(ctx: StudyContext, stage: str, section: str, kind: str, cfg: dict, at: str = "") -> None:
    """The config of a stage's runs, refused as the experiment would refuse it, without running it."""
    from graindem.experiments import check_experiment

    try:
        check_experiment(kind, cfg)
    except ValueError as exc:
        raise ValueError(f"{ctx.path}: the {stage} stage's {kind} runs{at} would refuse their config "
                         f"([{section}.experiment], [wheat], [wall]): {exc}") from None


def _check_design_runs(ctx: StudyContext) -> None:
    design, labels, _ = _design(ctx)
    for cfg, (_, row) in zip(_design_configs(ctx, design, _STAND_IN_CONTACT), design.iterrows()):
        point = ", ".join(f"{lab} = {row[lab]:g}" for lab in labels)
        at = f" at design run {int(row['run'])} ({point}, from [doe] ranges)"
        _check_runs(ctx, "doe", "repose", "repose", cfg, at)


def _check_verify_runs(ctx: StudyContext) -> None:
    cfg = ctx.experiment_config("repose", _STAND_IN_CONTACT, _STAND_IN_CONTACT)
    _check_runs(ctx, "verify", "repose", "repose", cfg)


def _check_compression(ctx: StudyContext) -> None:
    """The compression runs' config, and the experimental grain among the lab's compression tests."""
    from graindem.calibrate.study import load_study
    from graindem.lab import compression

    cfg = ctx.experiment_config("compression", _STAND_IN_CONTACT, _STAND_IN_CONTACT, _STAND_IN_BREAKAGE)
    _check_runs(ctx, "compression", "compression", "compression", cfg)
    name = ctx.value("compression.experimental_grain")
    if name != "median":
        # the lab folder the stage reads: this invocation's lab stage's, else the stored one's
        folder = ctx.lab_folder() if "lab" in ctx.plan else ctx.stage_result("lab")["lab_folder"]
        grains = compression.read_table(load_study(folder).path("synthetic", "compression_grains"),
                                        compression.GRAIN_COLUMNS)
        _refuse_unknown_grain(ctx, name, grains["grain"])


def _check_mill_runs(ctx: StudyContext) -> None:
    cfg = ctx.experiment_config("mill", _STAND_IN_CONTACT, _STAND_IN_CONTACT, _STAND_IN_BREAKAGE)
    _check_runs(ctx, "mill", "mill", "roller_mill", cfg)


# The keys of the study file's tables besides their rows of SETTINGS: the lists the design reads
# and the `experiment` table of the runs of each kind (experiment_config), which the experiments check.
_STRUCTURAL_KEYS = {"doe": tuple(_DESIGN_LISTS), "repose": ("experiment",), "compression": ("experiment",),
                    "mill": ("experiment",)}
_EXPERIMENT_TABLES = ("wheat", "wall")   # handed to the experiments whole, which refuse what they do not know


def _table_keys() -> dict[str, tuple[str, ...] | None]:
    """Each table of a study file -> the keys it allows; None where the experiments check them."""
    keys = {}
    for setting in SETTINGS.values():
        keys.setdefault(setting.section, []).append(setting.key)
    for section, structural in _STRUCTURAL_KEYS.items():
        keys.setdefault(section, []).extend(structural)
    return {section: tuple(sorted(k)) for section, k in keys.items()} | dict.fromkeys(_EXPERIMENT_TABLES)


# What a study file may hold: name -> a table's allowed keys (a dict: each of them a table with its
# own). [quick] holds overrides of the other tables, under the same rule as the tables they override.
TABLES = {**_table_keys(), "quick": _table_keys()}


def _refuse_unknown_keys(path, where: str, table: dict, allowed) -> None:
    """Refuse a key of `table` (the table [where]; the file itself where "") that `allowed` does
    not name, and so on into its sub-tables: a misspelt key would pass by, its setting read as
    missing or taking its default."""
    for key, value in table.items():
        if key not in allowed:
            raise _unknown_key(path, where, key, sorted(allowed))
        if isinstance(allowed, dict):
            if not isinstance(value, dict):
                raise ValueError(f"{path}: {f'[{where}] ' if where else ''}{key} = {value!r}; allowed: a table")
            if allowed[key] is not None:
                _refuse_unknown_keys(path, f"{where}.{key}" if where else key, value, allowed[key])


def _unknown_key(path, where: str, key: str, allowed: list[str]) -> ValueError:
    name = f"[{where}] {key}" if where else f"table [{key}]"
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    return ValueError(f"{path}: {name} is unknown{hint}; allowed: {', '.join(allowed)}")


EVERY_STAGE = ("study.seed",)   # every stage's record carries the seed


@dataclass(frozen=True)
class Stage:
    name: str
    run: object
    needs: tuple[str, ...]          # stages whose results it reads
    sections: tuple[str, ...]       # config tables it reads
    campaign: bool = False          # runs simulations: the runner and run store matter
    settings: tuple[str, ...] = ()  # the rows of SETTINGS it reads (besides EVERY_STAGE)
    check: object = None            # check(ctx): what else of the study file it would refuse, without running

    @property
    def reads(self) -> tuple[str, ...]:
        return EVERY_STAGE + self.settings


STAGES = (
    Stage("lab", _lab, (), ("study", "doe"), settings=("study.lab", "doe.target")),
    Stage("doe", _doe, ("lab",), ("study", "doe", "repose", "wheat", "wall"), campaign=True,
          settings=("doe.center",), check=_check_design_runs),
    Stage("rsm", _rsm, ("doe",), ("doe",), settings=("doe.center",), check=_design),
    Stage("solve", _solve, ("lab", "doe"), ("doe",), settings=("doe.center", "doe.confidence", "doe.solution_digits"),
          check=_design),
    Stage("verify", _verify, ("lab", "solve"), ("study", "verification", "repose", "wheat", "wall"), campaign=True,
          settings=("verification.replicates", "verification.seed_offset"), check=_check_verify_runs),
    Stage("tavares", _tavares, ("lab",), ("tavares",), settings=("tavares.a", "tavares.b", "tavares.t10_source")),
    Stage("compression", _compression, ("lab", "solve", "tavares"),
          ("study", "compression", "wheat", "wall"), campaign=True,
          settings=("compression.replicates", "compression.experimental_grain"), check=_check_compression),
    Stage("mill", _mill, ("lab", "solve", "tavares"), ("study", "mill", "wheat", "wall"), campaign=True,
          settings=("mill.replicates",), check=_check_mill_runs),
    Stage("report", _report, ("lab", "doe", "rsm", "solve", "verify", "tavares", "compression", "mill"), ("study",),
          settings=("study.name", "doe.center"), check=_design),   # the report draws the fitted surface
)
STAGE_NAMES = tuple(s.name for s in STAGES)


def _preflight(ctx: StudyContext) -> None:
    """Refuse, before the first stage starts, what a stage of this invocation would refuse: an
    earlier stage it needs that is neither stored nor run now, a setting out of its range, a
    config its runs would not take."""
    stages = [s for s in STAGES if s.name in ctx.plan]
    for stage in stages:
        for need in stage.needs:
            if need not in ctx.plan:
                ctx.stage_result(need)   # refuses on a missing upstream result
    for stage in stages:
        for name in stage.reads:
            ctx.value(name)
        if stage.check is not None:
            stage.check(ctx)


def _stage_file(ctx: StudyContext, name: str) -> Path:
    return ctx.out / "stages" / f"{name}.json"


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(to_jsonable(obj), sort_keys=True, allow_nan=False).encode()).hexdigest()


def _inputs_hash(ctx: StudyContext, stage: Stage) -> str:
    inputs = {"stage": stage.name, "version": graindem_version(), "quick": ctx.quick,
              "sections": {s: ctx.section(s) for s in stage.sections},
              "upstream": {n: ctx.results[n]["output_hash"] for n in stage.needs if n in ctx.results}}
    if stage.name == "lab":
        from graindem.calibrate.study import _inputs_hash as lab_files_hash, load_study

        inputs["lab_files"] = lab_files_hash(load_study(ctx.lab_folder()))
    if stage.campaign and ctx.runner is not None:
        inputs["runner"] = f"{ctx.runner.__module__}.{ctx.runner.__qualname__}"
    return _digest(inputs)


def _load_records(ctx: StudyContext) -> None:
    for name in STAGE_NAMES:
        path = _stage_file(ctx, name)
        if path.is_file():
            ctx.results[name] = json.loads(path.read_text())


def run_study_file(path, only: str | None = None, quick: bool = False, out=None, scheduler: str | None = None,
                   n_workers: int | None = None, runner=None, progress: bool = True, log=print) -> dict:
    """Run the study (or the stage `only`); returns {stage: "ran" | "unchanged"}. Every setting
    the stages read is checked before the first one starts (see check_study_file)."""
    ctx = _open_study(path, only, quick, out, scheduler, n_workers, runner, progress)
    with ctx.resources:
        return _run_stages(ctx, log)


def check_study_file(path, only: str | None = None, quick: bool = False, out=None) -> tuple[str, ...]:
    """Refuse, running nothing, what run_study_file with these options would refuse of the study
    file in any of its stages: a ValueError naming the file, the [section] key, the value and
    what is allowed. Returns the stages checked."""
    return _open_study(path, only, quick, out).plan


def _open_study(path, only, quick, out, scheduler=None, n_workers=None, runner=None, progress=True) -> StudyContext:
    """The study file read, its stored stage records loaded, and what no stage reads of it and
    what the stages of this invocation would refuse of it refused."""
    path = Path(path)
    config = load_study_file(path)
    _refuse_unknown_keys(path, "", config, TABLES)   # first: a misspelt key would read as missing below
    if only is not None and only not in STAGE_NAMES:
        raise ValueError(f"--only {only!r}; allowed: {', '.join(STAGE_NAMES)}")
    # [study] out with -quick in quick mode, unless [quick] gives the quick runs' own folder
    quick_study = config.get("quick", {}).get("study", {}) if quick else {}
    if "out" in quick_study:
        default_out = SETTINGS["study.out"].read(path, quick_study)
    else:
        default_out = SETTINGS["study.out"].read(path, config.get("study", {})) + ("-quick" if quick else "")
    ctx = StudyContext(path, config, Path(out) if out is not None else path.parent / default_out, quick, scheduler,
                       n_workers, runner, progress, plan=STAGE_NAMES if only is None else (only,))
    _load_records(ctx)
    _preflight(ctx)
    return ctx


def _run_stages(ctx: StudyContext, log) -> dict:
    status = {}
    for stage in STAGES:
        if stage.name not in ctx.plan:
            continue
        ctx.running = stage
        digest = _inputs_hash(ctx, stage)
        old = ctx.results.get(stage.name)
        if old is not None and old["inputs_hash"] == digest:
            status[stage.name] = "unchanged"
            log(f"{stage.name}: inputs unchanged, not rerun")
            continue
        log(f"{stage.name}: running")
        start = time.perf_counter()
        result = to_jsonable(stage.run(ctx))
        record = {"stage": stage.name, "inputs_hash": digest, "output_hash": _digest(result),
                  "graindem_version": graindem_version(), "quick": ctx.quick, "seed": ctx.seed,
                  "wall_s": time.perf_counter() - start, "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
                  "result": result}
        write_json(_stage_file(ctx, stage.name), record)
        ctx.results[stage.name] = record
        status[stage.name] = "ran"
        log(f"{stage.name}: done in {record['wall_s']:.1f} s")
    return status


# ---------------------------------------------------------------- command line

def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "study", help="run a calibration study: lab data, DOE campaign, fits, validation, report",
        description="Run the stages of a study file in order (" + ", ".join(STAGE_NAMES) + "); a stage whose "
                    "inputs have not changed is not rerun, and finished simulation runs are never repeated.")
    p.add_argument("study", type=Path, help="study file, e.g. examples/zhoumai22/study.toml")
    p.add_argument("--only", choices=STAGE_NAMES, default=None, help="run this stage alone")
    p.add_argument("--quick", action="store_true", help="fewer, smaller runs (minutes on 2 cores); every stage")
    p.add_argument("--scheduler", default=None, help="dask scheduler address, e.g. tcp://host:8786 "
                                                      "(default: a local cluster on this machine's cores)")
    p.add_argument("--workers", type=int, default=None, help="local cluster worker processes (default: cores)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: [study] out, -quick in quick mode unless [quick] study.out is set)")
    p.add_argument("--check", action="store_true",
                   help="check the study file as the stages of this invocation would, and run nothing")
    p.set_defaults(func=_main)


def _main(args) -> int:
    if args.check:
        checked = check_study_file(args.study, only=args.only, quick=args.quick, out=args.out)
        print(f"study file OK: {len(checked)} stage{'s' if len(checked) != 1 else ''} checked")
        return 0
    t0 = time.perf_counter()
    run_study_file(args.study, only=args.only, quick=args.quick, out=args.out, scheduler=args.scheduler,
                   n_workers=args.workers)
    print(f"study finished in {time.perf_counter() - t0:.0f} s")
    return 0
