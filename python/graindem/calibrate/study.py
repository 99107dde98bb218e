"""A calibration study from a folder: `graindem calibrate examples/zhoumai22`.

Runs every calibration step the folder's data allow, keeps the paper's published data
and the synthetic raw files apart, and writes a reproduction table, JSON, CSV and figures.
"""
from __future__ import annotations

import hashlib
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from graindem import tavares
from graindem.calibrate import figures, output, reproduction
from graindem.calibrate.damage import fit_damage_gamma
from graindem.calibrate.fracture import IllConditionedWarning, fit_lognormal, fit_size_effect, weighted_e50
from graindem.calibrate.reproduction import FIT_REL_TOL, Row, compare, printed_literals, rounding_tolerance
from graindem.calibrate.rsm import fit_response_surface
from graindem.lab import compression, drop_weight, friction, restitution, rolling
from graindem.lab.repose_image import angle_of_repose
from graindem.lab.size import assign_size_classes, equivalent_diameter
from graindem.lab.units import UnitError, parse_quantity

__all__ = ["StudyError", "Study", "load_study", "run_study"]

CONFIG_NAME = "calibrate.toml"
PUB, SYN = "published data", "synthetic data"


class StudyError(ValueError):
    """A study folder or configuration that cannot be run."""


@dataclass
class Study:
    folder: Path
    config: dict
    published: dict            # published_results.toml
    literals: dict             # its numbers as printed
    extra: dict                # further transcribed figures (strings as printed), optional

    def path(self, section: str, key: str) -> Path:
        try:
            rel = self.config[section][key]
        except KeyError:
            raise StudyError(f"{self.folder / CONFIG_NAME}: missing field [{section}] {key}") from None
        p = self.folder / rel
        if not p.is_file():
            raise StudyError(f"{self.folder / CONFIG_NAME}: [{section}] {key} = {rel!r}: file not found ({p})")
        return p

    def quantity(self, section: str, key: str, dimension: str) -> float:
        try:
            return parse_quantity(self.config[section][key], dimension, field=f"[{section}] {key}")
        except KeyError:
            raise StudyError(f"{self.folder / CONFIG_NAME}: missing field [{section}] {key}") from None
        except UnitError as exc:
            raise StudyError(f"{self.folder / CONFIG_NAME}: {exc}") from None

    def printed(self, key: str) -> str:
        return self.literals[key]

    def value(self, key: str) -> float:
        section, name = key.split(".")
        return self.published[section][name]


def load_study(folder) -> Study:
    folder = Path(folder)
    cfg_path = folder / CONFIG_NAME
    if not cfg_path.is_file():
        raise StudyError(f"{folder}: no {CONFIG_NAME} (a study folder holds a {CONFIG_NAME} naming its data files)")
    try:
        config = tomllib.loads(cfg_path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{cfg_path}: not valid TOML: {exc}") from None
    study = Study(folder, config, {}, {}, {})
    results = study.path("published", "results")
    text = results.read_text()
    study.published, study.literals = tomllib.loads(text), printed_literals(text)
    if "extra" in config.get("published", {}):
        study.extra = tomllib.loads(study.path("published", "extra").read_text())
    return study


def _inputs_hash(study: Study) -> str:
    h = hashlib.sha256((study.folder / CONFIG_NAME).read_bytes())
    for section in ("published", "synthetic"):
        for key in sorted(study.config.get(section, {})):
            h.update(study.path(section, key).read_bytes())
    return h.hexdigest()


# ---------------------------------------------------------------- published data

def _contact_table1(study, rows):
    groups = pd.read_csv(study.path("published", "contact_groups"), dtype={"mean": str})
    table1 = {"static_friction": "wheat_iron.static_friction", "rolling_friction": "wheat_iron.rolling_friction",
              "restitution": "wheat_iron.restitution"}
    for param, key in table1.items():
        texts = groups.loc[groups.parameter == param, "mean"].tolist()
        means = np.array(texts, dtype=float)
        rows.append(compare(PUB, "Table 1", f"{param} (mean of the group means)", study.value(key),
                            means.mean(), basis="arithmetic", printed=study.printed(key),
                            tolerance=rounding_tolerance(np.mean, means, texts)))


def _angle_of_repose(study, rows, results):
    table2 = pd.read_csv(study.path("published", "angle_of_repose"), dtype={"angle_deg": str})
    texts = table2["angle_deg"].tolist()
    a = np.array(texts, dtype=float)
    sd = lambda v: float(np.std(v, ddof=1))  # noqa: E731
    ww = "wheat_wheat"
    rows.append(compare(PUB, "Table 2", "experimental angle of repose, mean", study.value(f"{ww}.aor_target_deg"),
                        a.mean(), "deg", basis="arithmetic", printed=study.printed(f"{ww}.aor_target_deg"),
                        tolerance=rounding_tolerance(np.mean, a, texts),
                        note=f"the mean of the ten Table 2 values is {a.mean():.3f} deg"))
    rows.append(compare(PUB, "Table 2", "experimental angle of repose, SD (n - 1)",
                        study.value(f"{ww}.aor_target_sd_deg"), sd(a), "deg", basis="arithmetic",
                        printed=study.printed(f"{ww}.aor_target_sd_deg"), tolerance=rounding_tolerance(sd, a, texts),
                        note=f"SD with n in the denominator: {np.std(a):.3f} deg"))
    sim, sim_text = study.value(f"{ww}.aor_simulated_mean_deg"), study.printed(f"{ww}.aor_simulated_mean_deg")
    target, target_text = study.value(f"{ww}.aor_target_deg"), study.printed(f"{ww}.aor_target_deg")
    rel = lambda v: 100.0 * abs(v[0] - v[1]) / v[1]  # noqa: E731
    rows.append(compare(PUB, "Section 3.1.2", "relative error, simulated vs experimental angle",
                        study.value(f"{ww}.aor_relative_error_percent"), rel([sim, target]), "%",
                        basis="arithmetic", printed=study.printed(f"{ww}.aor_relative_error_percent"),
                        tolerance=rounding_tolerance(rel, [sim, target], [sim_text, target_text]),
                        note=f"from the printed 30.078 and 29.765; against the Table 2 mean "
                             f"{a.mean():.3f} deg it is {rel([sim, a.mean()]):.2f} %"))
    results["angle_of_repose"] = {"n": int(a.size), "mean_deg": a.mean(), "sd_deg": sd(a), "values_deg": a}
    return a.mean()


def _response_surface(study, rows, results, out, table2_mean):
    rs = study.config["response_surface"]
    factors, labels = rs["factors"], rs["labels"]
    if len(labels) != len(factors) or len(rs["ranges"]) != len(factors):
        raise StudyError(f"{study.folder / CONFIG_NAME}: [response_surface] factors, labels and ranges must have "
                         f"the same length, got {len(factors)}, {len(labels)}, {len(rs['ranges'])}")
    path = study.path("published", "box_behnken")
    df = pd.read_csv(path)
    missing = [c for c in [*factors, rs["response"]] if c not in df]
    if missing:
        raise StudyError(f"{path}: missing columns {missing}; found {list(df.columns)}")
    df = df.rename(columns=dict(zip(factors, labels)))
    ranges = {lab: tuple(r) for lab, r in zip(labels, rs["ranges"])}
    fit = fit_response_surface(df, rs["response"], labels, ranges=ranges)

    # Eq 15 coefficients (actual units) against the fit to Table 4
    eq15 = study.published["rsm_eq15"]
    term_of = {"b0": "Intercept", **_quadratic_terms(labels, "b{i}", "b{i}{i}", "b{i}{j}")}
    for key, term in term_of.items():
        ours = fit.coefficients_actual[term]
        note = ""
        if abs(ours - eq15[key]) > FIT_REL_TOL * abs(eq15[key]):
            note = f"printed/fitted = {eq15[key] / ours:.4f}"
        rows.append(compare(PUB, "Eq 15 from Table 4", f"coefficient {key} ({term})", eq15[key], ours,
                            printed=study.printed(f"rsm_eq15.{key}"), note=note))
    printed_eq15 = _eq15_printed(eq15, df, labels)
    rmse = float(np.sqrt(np.mean((printed_eq15 - df[rs["response"]]) ** 2)))
    rows.append(compare(PUB, "Eq 15 from Table 4", "RMS error of Eq 15 as printed against Table 4 (0 if it fitted)",
                        0.0, rmse,
                        "deg", tolerance=float(np.sqrt(fit.anova.loc["Residual", "MS"])), basis="fit",
                        note="tolerance: the fit's residual SD; Eq 15 as printed does not describe Table 4"))

    # Table 5 ANOVA
    anova_keys = {"model": "Model", "residual": "Residual", "lack_of_fit": "Lack of fit",
                  "pure_error": "Pure error", "total": "Total",
                  **_quadratic_terms(labels, "c{i}", "c{i}sq", "c{i}c{j}")}
    table5 = study.published["anova_table5"]
    literal = study.literals
    for key, source in anova_keys.items():
        printed_vals = [s.strip() for s in literal[f"anova_table5.{key}"].strip("[]").split(",")]
        for col, val, text in zip(("SS", "df", "F"), table5[key], printed_vals):
            rows.append(compare(PUB, "Table 5 ANOVA", f"{source} {col}", val, fit.anova.loc[source, col],
                                printed=text))
        p_text = study.extra.get("table5_p", {}).get(key)
        if p_text is not None:
            bound = "<" if p_text.startswith("<") else None
            rows.append(compare(PUB, "Table 5 ANOVA", f"{source} p", float(p_text.lstrip("<")),
                                fit.anova.loc[source, "p"], printed=p_text, bound=bound))
    centre = df[(df[labels] == pd.Series({lab: 0.5 * sum(ranges[lab]) for lab in labels})).all(axis=1)]
    y_c = centre[rs["response"]].to_numpy()
    for what, value, key in (("mean", y_c.mean(), "mean_deg"), ("SD (n - 1)", y_c.std(ddof=1), "sd_deg")):
        text = study.extra.get("centre_points", {}).get(key)
        if text is not None:
            rows.append(compare(PUB, "Section 3.1.2", f"centre-point replicates, {what}", float(text), value, "deg",
                                basis="arithmetic", printed=text, tolerance=0.0,
                                note=f"{len(y_c)} centre runs of Table 4"))
    results["response_surface"] = {
        "coefficients_actual": fit.coefficients_actual.to_dict(), "coefficients_coded": fit.coefficients_coded.to_dict(),
        "r2": fit.r2, "adj_r2": fit.adj_r2, "pred_r2": fit.pred_r2, "press": fit.press,
    }
    output.write_csv(out / "published" / "anova_table5.csv", fit.anova.rename_axis("source"), index=True)
    output.write_csv(out / "published" / "rsm_coefficients.csv", pd.DataFrame(
        {"coded": fit.coefficients_coded, "actual": fit.coefficients_actual}).rename_axis("term"), index=True)

    # the optimum against the target angle
    ww = study.published["wheat_wheat"]
    target = ww["aor_target_deg"]
    published_opt = {labels[0]: ww["restitution"], labels[1]: ww["static_friction"], labels[2]: ww["rolling_friction"]}
    pred, lo, hi = fit.prediction_interval(published_opt, rs.get("confidence", 0.95))
    conf = f"{100 * rs.get('confidence', 0.95):.0f} %"
    rows.append(compare(PUB, "Section 3.1.2 optimum", "angle predicted at the published optimum (fit to Table 4)",
                        target, pred, "deg", tolerance=hi - pred, basis="fit",
                        note=f"{conf} prediction interval [{lo:.3f}, {hi:.3f}] deg; the paper's own DEM runs at "
                             f"this point gave {ww['aor_simulated_mean_deg']} deg; tolerance: the interval"))
    at_opt_printed = float(_eq15_printed(eq15, pd.DataFrame({k: [v] for k, v in published_opt.items()}), labels)[0])
    rows.append(compare(PUB, "Section 3.1.2 optimum", "angle predicted at the published optimum (Eq 15 as printed)",
                        target, at_opt_printed, "deg", tolerance=hi - pred, basis="fit"))
    solution = fit.solve(target, confidence=rs.get("confidence", 0.95))
    for lab, key in zip(labels, ("restitution", "static_friction", "rolling_friction")):
        rows.append(compare(PUB, "Section 3.1.2 optimum", f"{lab} solving for {target} deg", ww[key],
                            solution.actual[lab], printed=study.printed(f"wheat_wheat.{key}"),
                            note=f"rule: {solution.rule}; predicted {solution.predicted:.3f} deg, {conf} PI "
                                 f"[{solution.prediction_interval[0]:.3f}, {solution.prediction_interval[1]:.3f}]"))
    fixed = {labels[0]: ww["restitution"], labels[1]: ww["static_friction"]}
    with_fixed = fit.solve(target, fixed=fixed, confidence=rs.get("confidence", 0.95))
    rows.append(compare(PUB, "Section 3.1.2 optimum", f"{labels[2]} for {target} deg with {labels[0]}, {labels[1]} "
                        "at the published values", ww["rolling_friction"], with_fixed.actual[labels[2]],
                        printed=study.printed("wheat_wheat.rolling_friction")))
    for_mean = fit.solve(table2_mean, confidence=rs.get("confidence", 0.95))
    results["optimum"] = {"target_deg": target, "published_point": published_opt,
                          "prediction_at_published_point": {"mean": pred, "pi": [lo, hi]},
                          "eq15_printed_at_published_point": at_opt_printed,
                          "solution": solution.__dict__, "solution_fixed_c1_c2": with_fixed.__dict__,
                          "solution_for_table2_mean": for_mean.__dict__}
    output.save_figure(out / "published" / "rsm_contours.png", figures.rsm_contours(
        fit, labels, {"published optimum": published_opt, f"graindem, {target} deg": solution.actual}))
    output.save_figure(out / "published" / "rsm_observed_vs_predicted.png", figures.observed_vs_predicted(
        df[rs["response"]], fit.predict(df), printed_eq15))
    return fit


def _eq15_printed(b, df, labels):
    """Eq 15 with the printed coefficients, evaluated in actual units."""
    c = [np.asarray(df[lab], dtype=float) for lab in labels]
    y = b["b0"] + sum(b[f"b{i + 1}"] * c[i] + b[f"b{i + 1}{i + 1}"] * c[i] ** 2 for i in range(len(c)))
    for i in range(len(c)):
        for j in range(i + 1, len(c)):
            y = y + b[f"b{i + 1}{j + 1}"] * c[i] * c[j]
    return np.asarray(y)


def _size_effect(study, rows, results, out):
    path = study.path("published", "size_classes")
    t6 = pd.read_csv(path, dtype=str)
    num = t6.astype(float)
    for k in range(len(t6)):
        texts = [t6.loc[k, c] for c in ("length_mm", "width_mm", "thickness_mm")]
        f = lambda v: float(equivalent_diameter(*v))  # noqa: E731
        vals = num.loc[k, ["length_mm", "width_mm", "thickness_mm"]].to_numpy()
        rows.append(compare(PUB, "Eq 12 / Table 6", f"equivalent diameter, class {k + 1}",
                            num.loc[k, "equivalent_diameter_mm"], f(vals), "mm", basis="arithmetic",
                            printed=t6.loc[k, "equivalent_diameter_mm"], tolerance=rounding_tolerance(f, vals, texts)))
    n = num["n"].to_numpy()
    for k in range(len(t6)):
        rows.append(compare(PUB, "Section 3.2.1", f"class {k + 1} weight = n / N", num.loc[k, "weight"],
                            n[k] / n.sum(), basis="arithmetic", printed=t6.loc[k, "weight"], tolerance=0.0,
                            note=f"n = {int(n[k])} of {int(n.sum())}"))
    e50, w = num["E50_J_per_kg"].to_numpy(), num["weight"].to_numpy()
    texts = t6["E50_J_per_kg"].tolist() + t6["weight"].tolist()
    k = len(e50)
    pub_e50 = study.value("tavares.E50_weighted_J_per_kg")
    means = {m: weighted_e50(e50, w, m, num["sigma"].to_numpy()) for m in ("arithmetic", "geometric", "mixture")}
    arith = lambda v: float(np.sum(v[:k] * v[k:]) / np.sum(v[k:]))  # noqa: E731  (weights normalised)
    rows.append(compare(PUB, "Section 3.2.1", "weighted E50 (arithmetic, printed weights)", pub_e50,
                        means["arithmetic"], "J/kg", basis="arithmetic",
                        printed=study.printed("tavares.E50_weighted_J_per_kg"),
                        tolerance=rounding_tolerance(arith, np.concatenate([e50, w]), texts),
                        note=f"geometric weighted mean {means['geometric']:.2f}; median of the weighted log-normal "
                             f"mixture {means['mixture']:.2f}; n-weighted arithmetic "
                             f"{weighted_e50(e50, n / n.sum()):.2f} J/kg: none gives {pub_e50}"))

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        fit = fit_size_effect(num["equivalent_diameter_mm"].to_numpy() * 1e-3, e50)
    tv = study.published["tavares"]
    d_mm = num["equivalent_diameter_mm"].to_numpy()
    pub_pred = tavares.e50(d_mm * 1e-3, tv["Einf_J_per_kg"], tv["d0_mm"] * 1e-3, tv["phi"])
    pub_r2 = 1.0 - np.sum((e50 - pub_pred) ** 2) / np.sum((e50 - e50.mean()) ** 2)
    warn = "; ".join(fit.warnings)
    for key, value, unit, se in (("Einf_J_per_kg", fit.e_inf, "J/kg", fit.stderr["e_inf"]),
                                 ("d0_mm", fit.d0 * 1e3, "mm", fit.stderr["d0"] * 1e3),
                                 ("phi", fit.phi, "", fit.stderr["phi"])):
        rows.append(compare(PUB, "Eq 3 from Table 6", key, tv[key], value, unit, printed=study.printed(f"tavares.{key}"),
                            note=f"standard error {se:.3g} {unit}; {warn}"))
    rows.append(compare(PUB, "Eq 3 from Table 6", "fit R^2", tv["fit_R2"], fit.r2,
                        printed=study.printed("tavares.fit_R2"),
                        note=f"R^2 of Eq 3 with the published E_inf, d0, phi on Table 6: {pub_r2:.1f} (they predict "
                             f"{', '.join(f'{v:.0f}' for v in pub_pred)} J/kg for Table 6's "
                             f"{', '.join(f'{v:.0f}' for v in e50)})"))
    results["size_effect"] = {"e_inf_J_per_kg": fit.e_inf, "d0_m": fit.d0, "phi": fit.phi, "r2": fit.r2,
                              "stderr": fit.stderr, "correlation": fit.correlation,
                              "condition_number": fit.condition_number, "dof": fit.dof,
                              "local_minima": fit.local_minima, "warnings": [str(c.message) for c in caught],
                              "published_parameters_r2": pub_r2, "weighted_e50": means}
    output.save_figure(out / "published" / "size_effect_eq3.png", figures.size_effect(d_mm, e50, {
        f"graindem fit (R²={fit.r2:.4f})": (fit.e_inf, fit.d0, fit.phi),
        "published E∞=73.4, d0=5.34 mm, φ=12.63": (tv["Einf_J_per_kg"], tv["d0_mm"] * 1e-3, tv["phi"])}))


def _impact_energy(study, rows, results):
    mb = study.quantity("drop_weight", "ball_mass", "mass")
    h1 = study.quantity("drop_weight", "drop_height", "length")
    m0 = study.quantity("drop_weight", "grain_mass", "mass")
    g = study.quantity("drop_weight", "g", "acceleration")
    dw = study.published["drop_weight"]
    f = lambda v: drop_weight.impact_energy(v[0] * 1e-3, v[1], v[2] * 1e-3, v[3])  # noqa: E731
    texts = [study.printed(f"drop_weight.{k}") for k in ("ball_mass_g", "drop_height_m", "grain_mass_g", "g")]
    ek = drop_weight.impact_energy(mb, h1, m0, g)
    mat = study.published["materials"]
    k_wheat = drop_weight.plane_strain_modulus(2 * mat["wheat_shear_modulus_Pa"] * (1 + mat["wheat_poisson"]),
                                               mat["wheat_poisson"])
    k_iron = drop_weight.plane_strain_modulus(2 * mat["roller_shear_modulus_Pa"] * (1 + mat["roller_poisson"]),
                                              mat["roller_poisson"])
    e = drop_weight.collision_energy_ratio(k_wheat, k_iron)
    rows.append(compare(PUB, "Eq 13-14", "impact energy Ek (e = 1)", dw["impact_energy_J_per_kg"], ek, "J/kg",
                        basis="arithmetic", printed=study.printed("drop_weight.impact_energy_J_per_kg"),
                        tolerance=rounding_tolerance(f, [mb * 1e3, h1, m0 * 1e3, g], texts),
                        note=f"reproduces only without the collision energy ratio; with Eq 7 e = {e:.5f} (Table 7 "
                             f"wheat against iron moduli; the ball's steel is not given) Ek = {ek * e:.1f} J/kg"))
    results["impact_energy"] = {"Ek_J_per_kg": ek, "collision_energy_ratio_eq7": e, "e_Ek_J_per_kg": e * ek}
    return ek


def _table9(study, rows):
    c = study.published["compression"]
    rel = lambda v: 100.0 * abs(v[0] - v[1]) / v[1]  # noqa: E731
    for what, sim, exp, err in (("fracture force", "simulated_peak_force_N", "experimental_peak_force_N",
                                 "relative_error_force_percent"),
                                ("fracture energy", "simulated_fracture_energy_mJ", "experimental_fracture_energy_mJ",
                                 "relative_error_energy_percent")):
        v = [c[sim], c[exp]]
        texts = [study.printed(f"compression.{sim}"), study.printed(f"compression.{exp}")]
        rows.append(compare(PUB, "Table 9", f"relative error, {what}", c[err], rel(v), "%", basis="arithmetic",
                            printed=study.printed(f"compression.{err}"), tolerance=rounding_tolerance(rel, v, texts)))


def _t10(study, rows):
    tv = study.published["tavares"]
    for key in ("A_percent", "b"):
        rows.append(compare(PUB, "Eq 9", f"t10 parameter {key}", tv[key], None,
                            note="not derivable: the paper gives t10 = 1.55 % and max t10 = 4.97 % from another "
                                 "study but no (e*Ek/E50, t10) pairs to fit Eq 9 to"))
    rows.append(compare(PUB, "Eq 5-6", "damage coefficient gamma", tv["gamma"], None,
                        note="not derivable: the drop-weight counts (Fig 16) are not published; see the synthetic "
                             "check"))


# ---------------------------------------------------------------- synthetic data

def _synthetic_contact(study, rows, results, out):
    groups = pd.read_csv(study.path("published", "contact_groups"))
    readers = {"static_friction": friction.read_friction_log, "rolling_friction": rolling.read_rolling_log,
               "restitution": restitution.read_restitution_log}
    summaries = []
    for param, read in readers.items():
        table = read(study.path("synthetic", param))
        table.insert(0, "parameter", param)
        summaries.append(table)
        pub = groups[groups.parameter == param].reset_index(drop=True)
        for i, g in pub.iterrows():
            row = table[table.group.str.endswith(str(g["group"]))].iloc[0]
            rows.append(compare(SYN, "Table 1 from raw logs", f"{param} group {g['group']} mean", g["mean"],
                                row["mean"], tolerance=0.001, basis="synthetic",
                                note=f"SD {row['sd']:.3f} (published {g['sd']}), n {int(row['n'])} ({g['n']})"))
        overall = table[table.group == "overall"].iloc[0]
        rows.append(compare(SYN, "Table 1 from raw logs", f"{param} overall (all grains pooled)",
                            study.value(f"wheat_iron.{param}"), overall["mean"], tolerance=0.001, basis="synthetic",
                            note=f"pooled SD {overall['sd']:.3f}"))
    summary = pd.concat(summaries, ignore_index=True)
    output.write_csv(out / "synthetic" / "contact_parameters.csv", summary)
    results["contact_parameters"] = summary


def _synthetic_compression(study, rows, results, out):
    cc = study.config["compression"]
    curves = compression.read_table(study.path("synthetic", "compression_curves"), compression.CURVE_COLUMNS)
    grains = compression.reduce_curves(
        compression.read_table(study.path("synthetic", "compression_grains"), compression.GRAIN_COLUMNS),
        curves, cc["drop_fraction"], cc["min_peak_fraction"])
    centres = np.array([parse_quantity(c, "length", field="[compression] size_class_centres")
                        for c in cc["size_class_centres"]])
    grains["size_class"] = assign_size_classes(grains["equivalent_diameter"], centres)
    t6 = pd.read_csv(study.path("published", "size_classes"))
    fits, plots = [], []
    for k, centre in enumerate(centres):
        E = grains.loc[grains.size_class == k, "specific_fracture_energy"].to_numpy()
        fit = fit_lognormal(E, method=cc.get("lognormal_method", "rank"))
        fits.append({"class": k + 1, "centre_mm": centre * 1e3, **fit.__dict__})
        plots.append((f"{centre * 1e3:.2f} mm (n={fit.n})", E, fit))
        rows.append(compare(SYN, "Eq 16-17, Eq 1 per class", f"E50 class {k + 1}", t6.loc[k, "E50_J_per_kg"], fit.e50,
                            "J/kg", tolerance=0.01 * t6.loc[k, "E50_J_per_kg"], basis="synthetic",
                            note=f"n = {fit.n}; R^2 {fit.r2:.4f}; KS D = {fit.ks_statistic:.3f}, p = "
                                 f"{fit.ks_pvalue:.3f} (optimistic: fitted parameters)"))
        rows.append(compare(SYN, "Eq 16-17, Eq 1 per class", f"sigma class {k + 1}", t6.loc[k, "sigma"], fit.sigma,
                            tolerance=0.01, basis="synthetic"))
    fits = pd.DataFrame(fits)
    weights = np.bincount(grains["size_class"], minlength=len(centres)) / len(grains)
    e50_w = weighted_e50(fits["e50"].to_numpy(), weights)
    rows.append(compare(SYN, "Section 3.2.1", "weighted E50 (arithmetic, n / N weights)",
                        study.value("tavares.E50_weighted_J_per_kg"), e50_w, "J/kg", tolerance=0.01 * e50_w,
                        basis="synthetic", note="the synthetic classes carry Table 6's E50, so this inherits the "
                                                "published-data discrepancy"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        size = fit_size_effect(centres, fits["e50"].to_numpy())
    rows.append(compare(SYN, "Eq 3 from synthetic class E50", "phi", study.value("tavares.phi"), size.phi,
                        basis="synthetic", tolerance=FIT_REL_TOL * study.value("tavares.phi"),
                        note=f"E_inf {size.e_inf:.1f} J/kg, d0 {size.d0 * 1e3:.3f} mm, R^2 {size.r2:.5f}; the "
                             "synthetic classes carry Table 6's E50, so this inherits the published-data mismatch"))
    output.write_csv(out / "synthetic" / "compression_grains.csv", grains)
    output.write_csv(out / "synthetic" / "lognormal_fits.csv", fits)
    output.save_figure(out / "synthetic" / "probability_plots.png", figures.probability_plots(plots))
    shown = []
    for name in grains["grain"].iloc[:: max(1, len(grains) // 4)][:4]:
        c = curves[curves.grain == name]
        g = grains[grains.grain == name].iloc[0]
        shown.append((name, c["displacement"].to_numpy() * 1e3, c["force"].to_numpy(),
                      g["fracture_displacement"] * 1e3, g["fracture_force"]))
    output.save_figure(out / "synthetic" / "compression_curves.png", figures.compression_curves(shown))
    results["compression"] = {"lognormal_fits": fits, "weighted_e50": e50_w, "class_weights": weights,
                              "size_effect": {"e_inf": size.e_inf, "d0_m": size.d0, "phi": size.phi, "r2": size.r2}}


def _synthetic_damage(study, rows, results, out, ek):
    path = study.path("synthetic", "drop_weight")
    table = drop_weight.read_drop_weight_log(path)
    e50 = study.quantity("damage", "e50", "specific_energy")
    sigma = float(study.config["damage"]["sigma"])
    fit = fit_damage_gamma(table["impact"], table["probability"], ek, e50, sigma)
    rows.append(compare(SYN, "Eq 5-6 from drop-weight counts", "damage coefficient gamma",
                        study.value("tavares.gamma"), fit.gamma, tolerance=0.5, basis="synthetic",
                        note=f"RMS error {fit.rmse:.4f} in probability; Ek = {ek:.1f} J/kg, E50 = {e50:g} J/kg, "
                             f"sigma = {sigma}"))
    output.write_csv(out / "synthetic" / "drop_weight_probability.csv",
                     table.assign(model=fit.predicted))
    output.save_figure(out / "synthetic" / "drop_weight_gamma.png", figures.drop_weight_fit(table, fit))
    results["damage"] = {"gamma": fit.gamma, "rmse": fit.rmse, "profile": {"gamma": fit.profile[0],
                                                                            "sse": fit.profile[1]}}


def _synthetic_repose(study, rows, results, out):
    from skimage import io

    image = io.imread(study.path("synthetic", "repose_image"))
    gray = image.astype(float) / 255.0
    res = angle_of_repose(gray)
    rows.append(compare(SYN, "Angle of repose from the pile image", "angle of repose",
                        study.value("wheat_wheat.aor_target_deg"), res.angle_deg, "deg", tolerance=0.3,
                        basis="synthetic", note=f"SE {res.stderr_deg:.3f} deg (line fit), flanks differ by "
                                                f"±{res.side_spread_deg:.3f} deg; image rendered at the published mean"))
    output.save_figure(out / "synthetic" / "repose_fit.png", figures.repose_fit(gray, res))
    results["repose_image"] = {"angle_deg": res.angle_deg, "stderr_deg": res.stderr_deg,
                               "side_spread_deg": res.side_spread_deg,
                               "flanks": [{"side": f.side, "angle_deg": f.angle_deg, "stderr_deg": f.stderr_deg,
                                           "n_columns": f.n_columns} for f in res.flanks]}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("graindem")
    except PackageNotFoundError:
        return "unknown"


def run_study(folder, out=None) -> pd.DataFrame:
    """Run the study in folder; write outputs under out (default folder/out). Returns the table."""
    study = load_study(folder)
    out = Path(out) if out is not None else study.folder / "out"
    rows: list[Row] = []
    results: dict = {}
    _contact_table1(study, rows)
    table2_mean = _angle_of_repose(study, rows, results)
    _response_surface(study, rows, results, out, table2_mean)
    _size_effect(study, rows, results, out)
    ek = _impact_energy(study, rows, results)
    _table9(study, rows)
    _t10(study, rows)
    if "synthetic" in study.config:
        _synthetic_contact(study, rows, results, out)
        _synthetic_compression(study, rows, results, out)
        _synthetic_damage(study, rows, results, out, ek)
        _synthetic_repose(study, rows, results, out)
    table = pd.DataFrame([r.as_dict() for r in rows])
    meta = {"graindem_version": _version(), "seed": None, "inputs_sha256": _inputs_hash(study),
            "study": str(study.folder), "tolerance_rule": reproduction.__doc__.strip()}
    output.write_csv(out / "reproduction.csv", table)
    output.write_json(out / "reproduction.json", {"meta": meta, "rows": table.to_dict(orient="records")})
    output.write_json(out / "results.json", {"meta": meta, **results})
    return table


def _quadratic_terms(labels, linear: str, square: str, cross: str) -> dict:
    """The paper's keys for the terms of a quadratic model (patterns in i, j, 1-based) -> the
    fit's term names ("c1", "c1^2", "c1:c2")."""
    terms = {}
    for i, lab in enumerate(labels, start=1):
        terms[linear.format(i=i)] = lab
        terms[square.format(i=i)] = f"{lab}^2"
    for i in range(1, len(labels) + 1):
        for j in range(i + 1, len(labels) + 1):
            terms[cross.format(i=i, j=j)] = f"{labels[i - 1]}:{labels[j - 1]}"
    return terms
