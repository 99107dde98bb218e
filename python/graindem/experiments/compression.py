"""Uniaxial compression in a texture analyser (paper sections 2.6.1 and 3.3).

One grain lies flat on a plate (long axis along x, thickness vertical) and an indenter, a flat
platen or a cylinder lying across the grain (axis y), starts `gap` above it and moves down at
the set speed (15 mm/min) for `duration` (Table 8: 10.2 s). The force on the indenter is sampled every `sample_interval` of loading, as the instrument logs it; the
displacement is the indenter travel beyond first geometric contact (an analyser zeroes at a
trigger force instead; the two differ by the µm the trigger force takes).

`speed_scale` > 1 drives the indenter that many times faster, sampling at the same
displacements, for quick runs: the loading stays quasi-static while the indenter moves much
slower than the grain's elastic response (test_experiments_compression checks the result
does not change materially). Fracture is the first force drop of `drop_fraction` below the
running peak (the lab reduction's rule), the energy is the area under the curve up to it.
A force drop with no breakage event is not fracture: it is flagged (force_drop_without_breakage).
A run stops at the end of the travel, `post_fracture_travel` after fracture, or at `max_force`.
"""
from __future__ import annotations

import numpy as np

import graindem as gd
from graindem.experiments.config import Field, known_sections, quick_scale, read_section
from graindem.experiments.physics import SECTIONS
from graindem.experiments.running import read_run_sections, run_until, setup_output, start_run
from graindem.lab.compression import CURVE_COLUMNS, fracture_energy, fracture_point
from graindem.lab.readers import read_table
from graindem.plotting import new_figure

__all__ = ["FIELDS", "COMPARE_FIELDS", "check", "run", "compare_curves"]

FIELDS = {
    "indenter": Field(kind="choice", choices=("flat", "cylinder"), default="flat"),
    "indenter_diameter": Field(dimension="length", unit="mm", min=0.1e-3, max=1.0, default=10e-3,
                               help="cylinder diameter (indenter = 'cylinder')"),
    "speed": Field(dimension="speed", unit="mm/min", min=1e-7, max=10.0, min_exclusive=True, default=0.25e-3),
    "duration": Field(dimension="time", unit="s", min=1e-4, max=1e4, default=10.2),
    "gap": Field(dimension="length", unit="mm", min=0.0, max=0.01, default=0.02e-3),
    "speed_scale": Field(min=1.0, max=1e5, default=1.0),
    "sample_interval": Field(dimension="time", unit="s", min=1e-6, max=10.0, default=0.01,
                             help="at the nominal speed; scaled with speed_scale"),
    "drop_fraction": Field(min=0.01, max=0.99, default=0.3),
    "min_peak_fraction": Field(min=0.0, max=0.99, default=0.2),
    "post_fracture_travel": Field(dimension="length", unit="mm", min=0.0, max=0.01, default=0.1e-3),
    "max_force": Field(dimension="force", unit="N", min=1e-3, max=1e5, default=500.0),
}
COMPARE_FIELDS = {
    "curve": Field(kind="path", default=None, help="CSV/xlsx with grain, displacement [mm], force [N]"),
    "grain": Field(kind="text", default=None, help="which grain's curve (default: the first)"),
    "sheet": Field(kind="text", default=None),
}
QUICK_DEFAULT = 0.01   # quick: the indenter 100 × faster


def _read(config: dict) -> dict:
    known_sections(config, SECTIONS | {"compression", "grains", "output", "compare"})
    p = read_section(config, "compression", FIELDS)
    p["quick_scale"] = quick_scale(config, QUICK_DEFAULT)
    p["speed_scale"] /= p["quick_scale"]
    return p


def _add_indenter(sim, p, top, material):
    if p["indenter"] == "flat":
        wall = sim.add_plane((0.0, 0.0, top + p["gap"]), (0.0, 0.0, -1.0), material)
    else:
        r = 0.5 * p["indenter_diameter"]
        length = 0.05
        wall = sim.add_cylinder((0.0, -0.5 * length, top + p["gap"] + r), (0.0, 1.0, 0.0), r, length, material)
    wall.velocity = (0.0, 0.0, -p["speed"] * p["speed_scale"])
    return wall


def _curve_metrics(disp, force, p) -> dict:
    peak = int(np.argmax(force))
    try:
        point = fracture_point(disp, force, p["drop_fraction"], p["min_peak_fraction"])
    except ValueError:
        return {"broken": False, "peak_force_N": float(force[peak]), "fracture_energy_mJ": None,
                "fracture_displacement_mm": None, "fracture_force_N": None}
    return {"broken": True, "peak_force_N": float(force[: point.index + 1].max()),
            "fracture_energy_mJ": 1e3 * fracture_energy(disp, force, point),
            "fracture_displacement_mm": 1e3 * point.displacement, "fracture_force_N": point.force}


def compare_curves(sim_disp, sim_force, exp_disp, exp_force, p) -> dict:
    """Relative errors of peak force and fracture energy, and the full-curve RMSE and R² over the
    displacement range both curves cover (simulation interpolated at the measured displacements)."""
    sim_m, exp_m = _curve_metrics(sim_disp, sim_force, p), _curve_metrics(exp_disp, exp_force, p)
    out = {"experiment_peak_force_N": exp_m["peak_force_N"], "experiment_fracture_energy_mJ": exp_m["fracture_energy_mJ"]}
    out["peak_force_rel_error"] = sim_m["peak_force_N"] / exp_m["peak_force_N"] - 1.0
    if sim_m["broken"] and exp_m["broken"]:
        out["fracture_energy_rel_error"] = sim_m["fracture_energy_mJ"] / exp_m["fracture_energy_mJ"] - 1.0
    else:
        out["fracture_energy_rel_error"] = None
    end = min(sim_disp.max(), exp_disp.max())
    sel = (exp_disp >= 0) & (exp_disp <= end)
    if sel.sum() < 3:
        out.update(rmse_N=None, r2=None, compared_to_mm=None)
        return out
    model = np.interp(exp_disp[sel], sim_disp, sim_force)
    resid = exp_force[sel] - model
    total = np.sum((exp_force[sel] - exp_force[sel].mean()) ** 2)
    out.update(rmse_N=float(np.sqrt(np.mean(resid**2))), r2=float(1.0 - np.sum(resid**2) / total),
               compared_to_mm=float(end * 1e3))
    return out


def _read_compare(config: dict):
    """The [compare] section and the experimental curve it names (None without one)."""
    cmp = read_section(config, "compare", COMPARE_FIELDS)
    return cmp, _experimental_curve(cmp) if cmp["curve"] is not None else None


def _experimental_curve(cmp: dict):
    table = read_table(cmp["curve"], CURVE_COLUMNS, sheet=cmp["sheet"])
    grain = cmp["grain"] if cmp["grain"] is not None else table["grain"].iloc[0]
    curve = table[table["grain"] == grain].sort_values("displacement", kind="stable")
    if curve.empty:
        raise ValueError(f"compare.grain = {grain!r} is not in {cmp['curve']}; it has "
                         f"{', '.join(map(str, table['grain'].unique()[:10]))} ...")
    return grain, curve["displacement"].to_numpy(float), curve["force"].to_numpy(float)


def _figure(disp, force, metrics, experiment):
    fig, (ax,) = new_figure(size=(6, 4))
    ax.plot(disp * 1e3, force, "b-", label="simulation")
    if experiment is not None:
        ax.plot(experiment[1] * 1e3, experiment[2], "k-", lw=0.8, alpha=0.7, label=f"experiment {experiment[0]}")
    if metrics["broken"]:
        ax.plot(metrics["fracture_displacement_mm"], metrics["fracture_force_N"], "ro", label="fracture")
    ax.set_xlabel("displacement (mm)")
    ax.set_ylabel("force (N)")
    ax.legend()
    return fig


def check(config: dict) -> None:
    """Refuses, without simulating, a config `run` would refuse before it starts (the same messages)."""
    _read(config)
    _read_compare(config)
    read_run_sections(config)


def run(config: dict, seed: int = 0, folder=None, progress: bool = False) -> dict:
    p = _read(config)
    cmp, experiment = _read_compare(config)
    physics, factory, output, rng, sim = start_run(config, seed, folder, "compression", p, compare=cmp)
    grain = factory.next(rng)
    gid = grain.add(sim, (0.0, 0.0, grain.half_thickness), physics.wheat)
    created = float(sim.masses().sum())
    sim.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), physics.wall)
    indenter = _add_indenter(sim, p, 2.0 * grain.half_thickness, physics.wall)
    setup_output(sim, output, folder)

    speed = p["speed"] * p["speed_scale"]
    series = {"time_s": [], "displacement_m": [], "force_N": []}
    state = {"peak": 0.0, "fracture_travel": None}

    def sample(s):
        t = s.time / p["speed_scale"]           # instrument time at the nominal speed
        f = max(0.0, float(indenter.force[2]))   # the grain pushes the indenter up
        series["time_s"].append(t)
        series["displacement_m"].append(speed * s.time - p["gap"])
        series["force_N"].append(f)
        state["peak"] = max(state["peak"], f)
        if state["fracture_travel"] is None and f < (1.0 - p["drop_fraction"]) * state["peak"] \
                and state["peak"] > 0 and len(s.breakage_events()):
            state["fracture_travel"] = speed * s.time

    def stop(s) -> bool:
        if series["force_N"][-1] >= p["max_force"]:
            return True
        ft = state["fracture_travel"]
        return ft is not None and speed * s.time >= ft + p["post_fracture_travel"]

    def save_series():
        if folder is not None:
            folder.write_csv("force_displacement.csv", series)

    if folder is not None:
        folder.on_interrupt.append(save_series)
    post_fracture_stop = None
    try:
        run_until(sim, p["duration"] / p["speed_scale"], p["sample_interval"] / p["speed_scale"],
                  stop=stop, sample=sample, progress=progress, label="compression")
    except gd.SimulationError as exc:
        # Pressing on after fracture squeezes the small fragments (their mass sits in contact
        # spheres smaller than their size) until the engine's overlap guard stops the run; the
        # curve up to fracture is complete by then, so that ends the test rather than failing it.
        if not len(sim.breakage_events()):
            raise
        post_fracture_stop = str(exc)
    save_series()
    disp, force = np.array(series["displacement_m"]), np.array(series["force_N"])
    keep = disp >= 0.0
    disp, force = np.concatenate([[0.0], disp[keep]]), np.concatenate([[0.0], force[keep]])
    if disp.size < 3:
        raise ValueError("compression: fewer than 3 samples after contact; lower compression.sample_interval "
                         "or lengthen compression.duration")
    metrics = _curve_metrics(disp, force, p)
    events = sim.breakage_events()
    # a drop with no breakage event is a contact artefact, not fracture (reported, see module doc)
    drop_without_breakage = bool(metrics["broken"] and not len(events))
    if drop_without_breakage:
        metrics = {**metrics, "broken": False, "fracture_energy_mJ": None, "fracture_displacement_mm": None,
                   "fracture_force_N": None, "peak_force_N": float(force.max())}
    balance = float(sim.masses().sum() + sim.fines_mass - created)
    result = {
        **metrics,
        "curve": [[float(d * 1e3), float(f)] for d, f in zip(disp, force)],
        "force_drop_without_breakage": drop_without_breakage,
        "stopped_at_max_force": bool(force.max() >= p["max_force"]),
        "breakage_events": int(len(events)),
        "stopped_after_fracture_by": post_fracture_stop,
        "absorbed_at_fracture_J_per_kg": float(events["absorbed_energy"].iloc[0]) if len(events) else None,
        "grain_mass_kg": created,
        "grain_fracture_energy_J_per_kg": float(sim.fracture_energy([gid])[0]) if not len(events) else None,
        "mass_balance_kg": balance,
        "speed_m_per_s": p["speed"], "speed_scale": p["speed_scale"],
        "time_step_s": float(sim.dt), "seed": int(seed), "grain_fit": factory.fit_summary(),
    }
    if experiment is not None:
        result["comparison"] = {"grain": experiment[0], **compare_curves(disp, force, experiment[1], experiment[2], p)}
    if folder is not None:
        folder.write_figure("force_displacement.png", _figure(disp, force, metrics, experiment))
    return result
