"""The study report: report.html (self-contained), report.json and the figures as PNG."""
from __future__ import annotations

import shutil
import time

import numpy as np
import pandas as pd

from graindem.calibrate import figures as calfig
from graindem.calibrate.output import atomic_write, save_figure, write_json
from graindem.report import figures as repfig
from graindem.report.html import esc, figure, fmt, page, table

__all__ = ["SECTIONS", "write_report"]

# id -> heading, in the order of the report
SECTIONS = {
    "contact": "Contact parameters, wheat–iron (lab)",
    "design": "Box–Behnken design and simulated angles of repose",
    "surface": "Response surface and ANOVA",
    "solution": "Chosen grain–grain parameters",
    "verification": "Verification at the solution",
    "fracture": "Fracture energy per size class",
    "size_effect": "Size effect of the fracture energy (Eq 3)",
    "damage": "Damage coefficient (Eq 5–6)",
    "compression": "Compression validation against experiment",
    "milling": "Roller milling with the calibrated wheat",
    "reproduction": "Reproduction of the paper's figures",
    "provenance": "Software, seeds and input hashes",
}


def _p(text) -> str:
    return f"<p>{esc(text)}</p>"


def write_report(ctx) -> dict:
    out, fig_dir = ctx.out, ctx.out / "figures"
    r = {name: ctx.stage_result(name) for name in ("lab", "doe", "rsm", "solve", "verify", "tavares", "compression",
                                                  "mill")}
    figs: dict[str, list[tuple[str, str]]] = {k: [] for k in SECTIONS}

    def add(section, name, fig, caption):
        figs[section].append((str(save_figure(fig_dir / name, fig)), caption))

    def copy(section, source, name, caption):
        figs[section].append((str(shutil.copyfile(source, fig_dir / name)), caption))

    from graindem.study import _surface

    fit, labels = _surface(ctx)
    design = pd.DataFrame(r["doe"]["design"])
    ok = design[design.status == "done"]
    add("design", "design_fit.png", repfig.design_fit(ok.angle_deg, fit.predict(ok), ok.angle_uncertainty_deg),
        "Simulated angle of each design run against the fitted response surface")
    add("surface", "rsm_contours.png", calfig.rsm_contours(fit, labels, {"solution": r["solve"]["parameters"]}),
        "Contours of the response surface, the third factor at the design centre; the chosen point marked")
    v = r["verify"]
    angles = [x["angle_deg"] for x in v["replicates"] if x["angle_deg"] is not None]
    add("verification", "verification.png", repfig.verification(angles, v["measured_deg"], v["measured_sd_deg"],
                                                               v["predicted_deg"], v["prediction_interval_deg"]),
        "Verification replicates against the measured angle of repose")
    lab_figs = out / "lab" / "synthetic"
    copy("fracture", lab_figs / "probability_plots.png", "fracture_probability.png",
         "Rank probabilities (Eq 17) of the specific fracture energies per class with the fitted log-normal (Eq 1)")
    t = r["tavares"]
    classes = pd.DataFrame(t["classes"])
    se = t["size_effect"]
    add("size_effect", "size_effect.png", calfig.size_effect(
        classes.centre_mm.to_numpy(), classes.e50.to_numpy(),
        {f"Eq 3 fit (R²={se['r2']:.4f})": (se["e_inf_J_per_kg"], se["d0_m"], se["phi"])}),
        "Median fracture energy of each size class and the Eq 3 fit")
    copy("damage", lab_figs / "drop_weight_gamma.png", "damage_fit.png",
         "Fraction of grains broken by each drop-weight impact and the Eq 1-2, 5-6 model with the fitted gamma")
    c = r["compression"]
    done_runs = [x for x in c["runs"] if x["status"] == "done"]
    add("compression", "compression_curves.png", repfig.compression_vs_experiment(done_runs, c["experimental_curve"]),
        "Force-displacement curves of the virtual compression test against the experimental curve")
    m = r["mill"]
    if m["sieves_mm"] is not None:
        add("milling", "milling_sizes.png", repfig.milling_sizes(m["sieves_mm"], m["feed_passing"], m["runs"]),
            "Size distribution of the feed and of the product through the nip, per milling run")

    bodies = {
        "contact": _contact(r["lab"]),
        "design": _design(design, labels, r["doe"]),
        "surface": _surface_body(r["rsm"]),
        "solution": _solution(r["solve"]),
        "verification": _verification(v),
        "fracture": _fracture(t, classes),
        "size_effect": _size_effect(se),
        "damage": _p(f"gamma = {fmt(t['damage']['gamma'])} (RMS error {fmt(t['damage']['rmse'], 3)} in the fraction "
                     f"broken); t10 (Eq 9): A = {fmt(t['t10']['a'])}, b = {fmt(t['t10']['b'])}. "
                     f"{t['t10']['source']}"),
        "compression": _compression(c),
        "milling": _milling(m),
        "reproduction": _reproduction(r["lab"]["reproduction"]),
        "provenance": _provenance(ctx),
    }
    sections = []
    for sid, heading in SECTIONS.items():
        html_figs = "".join(figure(path, cap) for path, cap in figs[sid])
        sections.append((sid, heading, bodies[sid] + html_figs))
    title = (ctx.value("study.name") or ctx.path.stem) + (" (quick mode)" if ctx.quick else "")
    report_html = out / "report.html"
    atomic_write(report_html, lambda fh: fh.write(page(f"graindem study: {title}", sections)))
    data = {"title": title, "provenance": _provenance_data(ctx), "stages": r,
            "figures": {k: [p for p, _ in v] for k, v in figs.items()}, "sections": list(SECTIONS)}
    write_json(out / "report.json", data)
    return {"html": str(report_html), "json": str(out / "report.json"), "figures": data["figures"]}


def _contact(lab):
    rows = pd.DataFrame(lab["contact_parameters"])
    return (_p("Means and spread of the wheat–iron contact parameters reduced from the raw lab logs, per group and "
               "pooled; the pooled means are the wheat–wall contact of every virtual test.")
            + table(rows, ["parameter", "group", "n", "mean", "sd"], 4)
            + _p(f"Measured angle of repose (target): {fmt(lab['measured_angle']['mean_deg'])} ± "
                 f"{fmt(lab['measured_angle']['sd_deg'], 3)} deg (n = {lab['measured_angle']['n']}); from the pile "
                 f"image: {fmt(lab['measured_angle']['image_deg'])} deg."))


def _design(design, labels, doe):
    failed = design[design.status != "done"]
    note = (f"{len(failed)} run(s) failed and are left out of the fit: " +
            "; ".join(f"run {int(x.run)}: {x.error}" for _, x in failed.iterrows())) if len(failed) else \
        "All runs finished."
    return (_p(f"{len(design)} virtual angle-of-repose runs (Box–Behnken with centre replicates; each run its own "
               f"seed). {note}") + _p(_resolution(design, labels))
            + table(design, ["run", *labels, "seed", "status", "angle_deg", "angle_uncertainty_deg", "wall_s"], 5))


def _resolution(design, labels) -> str:
    """Whether the design resolves the factors: its angle range against the centre replicates' scatter."""
    done = design[design.status == "done"]
    centre = done[np.all([np.isclose(done[k], design[k].median()) for k in labels], axis=0)]
    if len(centre) < 2:
        return "Fewer than two centre replicates finished: the packing scatter is unknown."
    sd, span = float(centre.angle_deg.std(ddof=1)), float(np.ptp(done.angle_deg))
    verdict = ("the factors' effect stands clear of the packing scatter" if span > 4.0 * sd else
               "the packing scatter is comparable to the factors' effect, so the surface below does not resolve "
               "the contact parameters (quick piles are too small: see graindem.experiments.repose)")
    return (f"Centre replicates (packing only) scatter by SD {fmt(sd, 3)} deg; the design's angles span "
            f"{fmt(float(done.angle_deg.min()))}–{fmt(float(done.angle_deg.max()))} deg: {verdict}.")


def _surface_body(rsm):
    anova = pd.DataFrame(rsm["anova"])
    return (f"<p><code>{esc(rsm['equation'])}</code></p>"
            + _p(f"R² = {fmt(rsm['r2'], 4)}, adjusted R² = {fmt(rsm['adj_r2'], 4)}, predicted R² = "
                 f"{fmt(rsm['pred_r2'], 4)}. {_significance(anova)} ANOVA with partial sums of squares in coded units:")
            + table(anova, ["source", "SS", "df", "MS", "F", "p"], 4))


def _significance(anova, alpha=0.05) -> str:
    """Whether the model explains the angles better than their scatter (its F test)."""
    p = float(anova.loc[anova.source == "Model", "p"].iloc[0])
    if p < alpha:
        return f"The model is significant (p = {fmt(p, 3)}, below {alpha})."
    return (f"The model is not significant (p = {fmt(p, 3)}, not below {alpha}): the surface does not explain the angles "
            f"better than their scatter, so the solution below does not calibrate the contact; more replicates or "
            f"larger piles are needed.")


def _solution(sol):
    rows = [{"factor": k, "value": val, "coded": sol["coded"][k]} for k, val in sol["parameters"].items()]
    lo, hi = sol["prediction_interval_deg"]
    return (table(rows, ["factor", "value", "coded"], 4)
            + _p(f"Target {fmt(sol['target_deg'])} deg; predicted {fmt(sol['predicted_deg'])} deg, "
                 f"{100 * sol['confidence']:.0f} % prediction interval [{fmt(lo)}, {fmt(hi)}] deg.")
            + _p(f"Why this point: {sol['why']}.")
            + _p(f"The verification and compression runs take it to {sol['solution_digits']} significant figures "
                 f"(the same piles on every machine): "
                 + ", ".join(f"{k} = {v:g}" for k, v in sol["run_parameters"].items())
                 + f", predicted {fmt(sol['run_predicted_deg'])} deg."))


def _verification(v):
    return (table(v["replicates"], ["seed", "status", "angle_deg", "error"], 5)
            + _p(f"Mean {fmt(v['mean_deg'])} deg, SD {fmt(v['sd_deg'], 3)} deg, against the measured "
                 f"{fmt(v['measured_deg'])} ± {fmt(v['measured_sd_deg'], 3)} deg: relative error "
                 f"{fmt(v['relative_error_percent'], 3)} %."))


def _fracture(t, classes):
    return (table(classes, ["class", "centre_mm", "n", "e50", "sigma", "r2", "ks_statistic", "ks_pvalue"], 4)
            + _p(f"Weighted E50 {fmt(t['weighted_e50'])} J/kg (class weights "
                 f"{', '.join(fmt(w, 3) for w in t['class_weights'])})."))


def _size_effect(se):
    warn = "".join(f'<p class="warn">Conditioning warning: {esc(w)}</p>' for w in se["warnings"])
    return (_p(f"E∞ = {fmt(se['e_inf_J_per_kg'])} J/kg (± {fmt(se['stderr']['e_inf'], 3)}), d0 = "
               f"{fmt(se['d0_m'] * 1e3)} mm (± {fmt(se['stderr']['d0'] * 1e3, 3)}), φ = {fmt(se['phi'])} "
               f"(± {fmt(se['stderr']['phi'], 3)}), R² = {fmt(se['r2'], 5)}, condition number "
               f"{fmt(se['condition_number'], 3)}.") + (warn or _p("No conditioning warning.")))


def _compression(c):
    rows = [{"quantity": k, "simulated mean": s["simulated_mean"], "simulated SD": s["simulated_sd"],
             "experimental": s["experimental"], "relative error %": s["relative_error_percent"]}
            for k, s in c["summary"].items()]
    runs = [{k: x.get(k) for k in ("seed", "status", "broken", "peak_force_N", "fracture_energy_mJ",
                                   "fracture_displacement_mm", "rmse_N", "r2", "error")} for x in c["runs"]]
    un = c["unbroken"]
    broke = _p(f"{c['broken']} of {c['finished']} simulated grains broke within the loading; the peak force and "
               "fracture energy above are over those that broke."
               + (f" The others did not break: the force at the end of loading was "
                  f"{', '.join(fmt(f, 4) for f in un['end_force_N'])} N, below what their sampled fracture energies "
                  f"({', '.join(fmt(e, 4) for e in un['fracture_energy_J_per_kg'])} J/kg) need with these contact "
                  "stiffnesses." if un["end_force_N"] else ""))
    return (table(rows, digits=5) + broke
            + _p("Per run; RMSE and R² of the force against the experimental curve over the displacements both "
                 "cover:") + table(runs, digits=4))


def _milling(m):
    runs = [{k: x.get(k) for k in ("seed", "status", "grains_fed", "broken_fraction", "feed_d50_mm", "product_d50_mm",
                                   "reduction_ratio", "specific_energy_kWh_per_t", "mean_force_fast_N",
                                   "peak_force_N", "stopped_by", "error")} for x in m["runs"]]
    s = m["summary"]

    def mean(key, digits=3):
        x = s[key]
        return "none" if x["mean"] is None else fmt(x["mean"], digits) + (f" ± {fmt(x['sd'], 2)}" if x["sd"] else "")

    stopped = m["finished"] - m["completed"]
    note = (f" {stopped} run(s) did not empty the mill: fragments larger than the gap that the size effect leaves "
            "all but unbreakable were squeezed until the engine's overlap guard stopped the run (stopped_by), or "
            "the run reached its time limit; their figures are over what had passed." if stopped else "")
    st = m["settings"]
    return (_p(f"Grains of the calibrated wheat fed into the nip of two smooth rolls (roll surfaces "
               f"{fmt(st['roll_surface_speed_fast_m_per_s'], 3)} and {fmt(st['roll_surface_speed_slow_m_per_s'], 3)} "
               f"m/s; the mean grain meets both rolls {fmt(st['nip_angle_mean_grain_deg'], 3)} deg above the nip); "
               f"{m['completed']} of {len(m['runs'])} runs emptied the mill.{note}")
            + _p(f"Over the runs: broken share {mean('broken_fraction')}, product d50 {mean('product_d50_mm')} mm "
                 f"(reduction ratio {mean('reduction_ratio')}), specific energy {mean('specific_energy_kWh_per_t')} "
                 f"kWh/t, mean separating force on the fast roll {mean('mean_force_fast_N')} N.")
            + table(runs, digits=4))


def _reproduction(rows):
    frame = pd.DataFrame(rows)
    checked = frame["reproduces"].dropna()
    return (_p(f"{int(checked.astype(bool).sum())} of {len(checked)} checkable figures reproduce; "
               f"{len(frame) - len(checked)} cannot be checked from what was published.")
            + table(frame, ["section", "step", "quantity", "unit", "published", "graindem", "tolerance", "reproduces",
                            "note"], 5))


def _provenance_data(ctx):
    from graindem.campaign import graindem_version

    return {"graindem_version": graindem_version(), "study_file": str(ctx.path), "quick": ctx.quick,
            "seed": ctx.seed, "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "lab_inputs_sha256": ctx.stage_result("lab")["lab_inputs_sha256"],
            "stages": {n: {"inputs_hash": rec["inputs_hash"], "output_hash": rec["output_hash"],
                           "wall_s": rec["wall_s"], "finished_at": rec["finished_at"]}
                       for n, rec in ctx.results.items() if n != "report"}}


def _provenance(ctx):
    d = _provenance_data(ctx)
    seeds = ctx.stage_result("doe")["design"]
    rows = [{"stage": n, **s} for n, s in d["stages"].items()]
    return (_p(f"graindem {d['graindem_version']}; study file {d['study_file']}; quick mode: {fmt(d['quick'])}; "
               f"base seed {d['seed']} (design run seeds {seeds[0]['seed']}–{seeds[-1]['seed']}); "
               f"lab input files sha256 {d['lab_inputs_sha256']}.")
            + table(rows, ["stage", "inputs_hash", "output_hash", "wall_s", "finished_at"], 4))
