"""Angle of repose, the paper's two-box discharge (section 2.5.2).

Geometry (x along the boxes, y across, z up): the upper box [0, Lu] × [0, D] has a floor with
a discharge slot [Lu − S, Lu] at its right end, closed by a baffle; the lower box [Lu − Ll, Lu]
sits under it, right walls aligned (the walls are built one per surface: see `run`). Grains are inserted at random places and orientations in a
column over the upper floor, none overlapping (`_fill`), fall and settle until the kinetic energy
is below ½·M·v_rest²; the baffle then slides out along +y at the set speed and is removed once
clear; the grains flow until the kinetic energy is below the same threshold. Two piles remain:
the slope left in the upper box (falling to the slot) and the heap in the lower box (against its
right wall). The run's `timeseries.csv` has the kinetic energy at every check and, once the
baffle is out, both piles' angles as they form; `end_state.ckpt` holds the piles at rest, to
continue (`gd.Simulation.load`) and measure again with `pile_angles`. The default boxes hold
the paper's 50 g (~500 grains at Table 7's density) ~17 mm deep over a 31 mm upper floor, so
the upper pile is a wedge from the left wall to the slot.

Quick runs (quick = s): s of the mass in boxes whose every dimension is scaled by s^(1/3), so the
bed's height-to-length ratio and the piles' shapes are kept; the depth and the slot are kept at
least 2.5 grain lengths so grains still pass without arching. At s = 0.3 (150 grains) the piles
span only 3-6 grain lengths and the packing decides their angle by ±5° from seed to seed: quick
angles show the procedure working, not the contact parameters' effect.

Angle of each pile: its free surface is the height of the highest grain centre in bins half a
grain length wide (empty bins at floor level); a straight line is fitted to the bins between
15 % and 85 % of the surface's relief, leaving out the rounded crest and the toe. A pile with a
relief under two grain thicknesses is flat and fitted over all bins. The uncertainty is the
line fit's standard error (surface roughness is correlated, so it is optimistic), combined
over the piles as √(Σ SE²)/n; replicates with other seeds give the packing spread.
"""
from __future__ import annotations

import math

import numpy as np

import graindem as gd
from graindem.experiments.config import Field, known_sections, quick_scale, read_section
from graindem.experiments.grains import GrainFactory, random_orientations
from graindem.experiments.physics import SECTIONS
from graindem.experiments.running import read_run_sections, run_until, setup_output, start_run
from graindem.plotting import new_figure

__all__ = ["FIELDS", "check", "run", "pile_angle", "pile_angles"]

FIELDS = {
    "mass": Field(dimension="mass", unit="g", min=1e-5, max=10.0, min_exclusive=True, default=0.05),
    "upper_length": Field(dimension="length", unit="mm", min=5e-3, max=2.0, default=0.055),
    "lower_length": Field(dimension="length", unit="mm", min=5e-3, max=2.0, default=0.08),
    "depth": Field(dimension="length", unit="mm", min=2e-3, max=2.0, default=0.024),
    "upper_height": Field(dimension="length", unit="mm", min=5e-3, max=2.0, default=0.05),
    "lower_height": Field(dimension="length", unit="mm", min=5e-3, max=2.0, default=0.05),
    "opening": Field(dimension="length", unit="mm", min=1e-3, max=2.0, default=0.024),
    "baffle_speed": Field(dimension="speed", unit="m/s", min=1e-3, max=100.0, default=1.0),
    "rest_speed": Field(dimension="speed", unit="mm/s", min=1e-6, max=10.0, default=5e-3,
                        help="at rest when kinetic energy < ½ M v², v this speed"),
    "max_settle_time": Field(dimension="time", unit="s", min=1e-3, max=1e3, default=1.5),
    "max_flow_time": Field(dimension="time", unit="s", min=1e-3, max=1e3, default=4.0),
    "min_flow_time": Field(dimension="time", unit="s", min=0.0, max=1e3, default=0.1),
    "check_interval": Field(dimension="time", unit="ms", min=1e-5, max=1.0, default=5e-3),
    "time_step": Field(min=0.01, max=0.5, default=0.2, help="fraction of the Rayleigh time"),
}
_FILL_FRACTION = 0.2   # solid fraction the insertion column starts at (loose random packing ~0.6)
_TRIES = 50            # insertion tries before the column grows by 10 %
QUICK_DEFAULT = 0.3   # quick: 30 % of the mass in boxes scaled by 0.3^(1/3) = 0.67 (module doc)
_MIN_PASSAGE = 2.5    # grain lengths: the narrowest depth and slot quick scaling makes (grains must not arch)
_SCALED = ("upper_length", "lower_length", "depth", "upper_height", "lower_height", "opening")


def _read(config: dict, grain_length: float) -> dict:
    known_sections(config, SECTIONS | {"repose", "grains", "output"})
    p = read_section(config, "repose", FIELDS)
    s = quick_scale(config, QUICK_DEFAULT)
    p["mass"] *= s
    # every box dimension by s^(1/3): the bed's height-to-length ratio and so the piles' shapes stay
    for name in _SCALED:
        p[name] *= s ** (1.0 / 3.0)
    for name in ("depth", "opening"):
        p[name] = max(p[name], min(_MIN_PASSAGE * grain_length, p[name] / s ** (1.0 / 3.0)))
    p["quick_scale"] = s
    if p["opening"] >= p["upper_length"]:
        raise ValueError(f"repose.opening = {p['opening'] * 1e3:g} mm must be shorter than repose.upper_length "
                         f"({p['upper_length'] * 1e3:g} mm after quick scaling)")
    if p["lower_length"] < p["opening"]:
        raise ValueError("repose.lower_length must be at least repose.opening (the slot lies over the lower box)")
    return p


def _fill(sim, factory, rng, p, material, floor_z):
    """Grains dropped into the upper box at random places and orientations, none overlapping.

    Random sequential insertion: each grain is tried at random positions in a column over the
    floor, sphere by sphere against those placed, and the column grows when a grain finds no room
    in `_TRIES` tries. This packs ~3x denser than a lattice of bounding spheres, so the bed falls
    less far and settles sooner. Returns ids, the top of the column, grain length and thickness."""
    grains, mass = [], 0.0
    while mass < p["mass"]:
        g = factory.next(rng)
        grains.append(g)
        mass += g.volume * material.density
    reach = max(g.radius for g in grains)
    lo = np.array([reach, reach, floor_z + reach])
    span = np.array([p["upper_length"], p["depth"], 0.0]) - 2.0 * reach
    if (span[:2] <= 0).any():
        raise ValueError(f"repose: the upper box ({p['upper_length'] * 1e3:g} × {p['depth'] * 1e3:g} mm) is "
                         f"narrower than one grain ({2e3 * reach:.3g} mm long)")
    volume = sum(g.volume for g in grains)
    span[2] = volume / (_FILL_FRACTION * p["upper_length"] * p["depth"])
    q = random_orientations(rng, len(grains))
    placed = np.empty((0, 4))
    ids = []
    for k, g in enumerate(grains):
        for attempt in range(_TRIES * 10):
            if attempt and attempt % _TRIES == 0:
                span[2] *= 1.1
            centre = lo + rng.random(3) * span
            spheres = g.spheres_at(centre, q[k])
            # Only spheres within 2.5 reaches of the centre on every axis can touch this grain
            # (2 would do: the rest are left out with a margin, so no rounding decides).
            near = placed[(np.abs(placed[:, :3] - centre) < 2.5 * reach).all(axis=1)]
            gap = np.linalg.norm(spheres[:, None, :3] - near[None, :, :3], axis=2) \
                - spheres[:, None, 3] - near[None, :, 3]
            if not (gap < 0).any():
                break
        else:
            raise ValueError(f"repose: no room for grain {k + 1} of {len(grains)} in the upper box")
        placed = np.vstack([placed, spheres])
        ids.append(g.add(sim, tuple(centre), material, tuple(q[k])))
    top = float((placed[:, 2] + placed[:, 3]).max())
    return np.array(ids), top, 2.0 * reach, 2.0 * max(g.half_thickness for g in grains)


def pile_angle(x, z, lo, hi, floor, bin_width, thickness) -> dict:
    """Angle (deg) of the free surface of grains with centres (x, z) over [lo, hi] (module doc)."""
    edges = np.arange(lo, hi + 1e-12, bin_width)
    if edges.size < 4:
        edges = np.linspace(lo, hi, 4)
    centres = 0.5 * (edges[1:] + edges[:-1])
    height = np.full(centres.size, floor)
    idx = np.digitize(x, edges) - 1
    inside = (idx >= 0) & (idx < centres.size)
    np.maximum.at(height, idx[inside], z[inside])
    relief = height.max() - height.min()
    if relief < 2.0 * thickness:
        use = np.ones(centres.size, dtype=bool)
    else:
        low, high = height.min() + 0.15 * relief, height.min() + 0.85 * relief
        use = (height >= low) & (height <= high)
        if use.sum() < 3:
            use = np.ones(centres.size, dtype=bool)
    slope, intercept, se = _line_fit(centres[use], height[use])
    return {"angle_deg": math.degrees(math.atan(abs(slope))), "stderr_deg": math.degrees(se / (1.0 + slope**2)),
            "slope": slope, "intercept": intercept, "bins_x": centres, "bins_z": height, "used": use}


def _line_fit(x, y) -> tuple[float, float, float]:
    """Least-squares line through ≥ 3 points of distinct x: slope, intercept, the slope's standard
    error (scipy's linregress, in closed form: it costs 2 ms a call, and the piles are fitted at
    every check as they form)."""
    dx, dy = x - x.mean(), y - y.mean()
    sxx = float(dx @ dx)
    slope = float(dx @ dy) / sxx
    residual = dy - slope * dx
    return slope, float(y.mean() - slope * x.mean()), math.sqrt(float(residual @ residual) / (x.size - 2) / sxx)


def _piles(pos, p, floor_z, grain_length, grain_thickness):
    """Which bodies lie in the upper and the lower box, and each box's pile (`pile_angle`)."""
    lu, ll, s = p["upper_length"], p["lower_length"], p["opening"]
    x, y, z = pos.T
    inside_y = (y >= 0) & (y <= p["depth"])
    upper = inside_y & (x >= 0) & (x <= lu) & (z >= floor_z)
    lower = inside_y & (x >= lu - ll) & (x <= lu) & (z >= 0) & (z < floor_z)
    base = 0.5 * grain_thickness
    bins = 0.5 * grain_length   # about a grain's width: the finest bins that each hold a surface grain
    piles = {
        "upper": pile_angle(x[upper], z[upper], 0.0, lu - s, floor_z + base, bins, grain_thickness),
        "lower": pile_angle(x[lower], z[lower], lu - ll, lu, base, bins, grain_thickness),
    }
    return (upper, lower), piles


def pile_angles(positions, config: dict, grain_length: float, grain_thickness: float) -> dict:
    """The upper and the lower pile's angles (deg) of bodies at `positions` (N × 3, m) in the
    boxes of `config`, measured as `run` measures them; `grain_length` and `grain_thickness` are
    its result's `grain_length_m` and `grain_thickness_m`. For a pile `run` left (a run folder's
    `end_state.ckpt`) and then continued: left to creep, tilted, shaken."""
    p = _read(config, GrainFactory(config).max_length())
    piles = _piles(np.asarray(positions), p, p["lower_height"], grain_length, grain_thickness)[1]
    return {k: piles[k]["angle_deg"] for k in ("upper", "lower")}


def _figure(p, x, z, r, piles, floor_z):
    lu, ll, s = p["upper_length"], p["lower_length"], p["opening"]
    fig, (ax,) = new_figure(size=(7, 5))
    ax.scatter(x * 1e3, z * 1e3, s=(r * 1e3) ** 2 * 6, c="tan", edgecolors="k", linewidths=0.2)
    k = 1e3
    top = floor_z + p["upper_height"]
    ax.plot([0, 0, (lu - s) * k], [top * k, floor_z * k, floor_z * k], "k-")
    ax.plot([lu * k, lu * k], [0, top * k], "k-")
    ax.plot([(lu - ll) * k, (lu - ll) * k, lu * k], [p["lower_height"] * k, 0, 0], "k-")
    for name, pile in piles.items():
        xs = pile["bins_x"][pile["used"]]
        ax.plot(pile["bins_x"] * k, pile["bins_z"] * k, ".", color="0.4", ms=3)
        ax.plot(xs * k, (pile["intercept"] + pile["slope"] * xs) * k, "r-", lw=2)
        ax.annotate(f"{name}: {pile['angle_deg']:.1f}°", (xs.mean() * k, (pile["bins_z"].max()) * k + 3), color="r")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title("angle of repose: side view, grain centres, fitted free surfaces")
    return fig


def _history_figure(series, t_open, rest_ke):
    """Kinetic energy against the rest threshold, and the piles' angles as they form."""
    t = np.asarray(series["time_s"])
    fig, (top, bottom) = new_figure(1, 2, (7, 3), sharex=True)
    top.semilogy(t, series["kinetic_energy_J"], "k-", lw=1)
    top.axhline(rest_ke, color="r", ls="--", lw=1, label="at rest below")
    top.axvline(t_open, color="0.5", lw=1, label="baffle pulled")
    top.set_ylabel("kinetic energy (J)")
    top.legend(loc="upper right")
    for k in ("upper", "lower"):
        bottom.plot(t, series[f"angle_{k}_deg"], lw=1, label=f"{k} pile")
    bottom.set_xlabel("time (s)")
    bottom.set_ylabel("angle (deg)")
    bottom.legend(loc="lower right")
    top.set_title("angle of repose: the run's history")
    return fig


def check(config: dict) -> None:
    """Refuses, without simulating, a config `run` would refuse before it starts (the same messages)."""
    factory = GrainFactory(config)
    _read(config, factory.max_length())
    read_run_sections(config, factory)


def run(config: dict, seed: int = 0, folder=None, progress: bool = False) -> dict:
    factory = GrainFactory(config)
    p = _read(config, factory.max_length())
    physics, factory, output, rng, sim = start_run(config, seed, folder, "repose", p, factory)
    wall = physics.wall
    lu, ll, depth, s = p["upper_length"], p["lower_length"], p["depth"], p["opening"]
    floor_z = p["lower_height"]
    ids, fill_top, grain_length, grain_thickness = _fill(sim, factory, rng, p, physics.wheat, floor_z)
    created = float(sim.masses().sum())
    upper_top = max(floor_z + p["upper_height"], fill_top)
    # One wall for each surface the grains meet. The front, back and right walls are the two
    # boxes' both: planes, not two boxes' sides meeting at the upper floor (a seam there, where
    # a grain at the junction touches both). Planes close the lower box too: nothing leaves it.
    sim.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), wall)
    sim.add_plane((0.0, depth, 0.0), (0.0, -1.0, 0.0), wall)
    sim.add_plane((lu, 0.0, 0.0), (-1.0, 0.0, 0.0), wall)
    sim.add_plane((lu - ll, 0.0, 0.0), (1.0, 0.0, 0.0), wall)
    sim.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), wall)
    # the upper box's left wall, from its floor up, and its floor beside the slot
    sim.add_rectangle((0.0, 0.0, floor_z), (0.0, depth, 0.0), (0.0, 0.0, upper_top - floor_z), wall)
    sim.add_rectangle((0.0, 0.0, floor_z), (lu - s, 0.0, 0.0), (0.0, depth, 0.0), wall)
    margin = grain_length
    baffle = sim.add_rectangle((lu - s - margin, 0.0, floor_z), (s + 2 * margin, 0.0, 0.0), (0.0, depth, 0.0), wall)
    # The engine's default with clumps is 10 % of the Rayleigh time, for clumps pressed by many
    # contacts at once (between plates); a gravity-driven pile never loads a grain like that,
    # and 20 % (the default) is stable here and twice as fast. Over seeds 0-23 the paper's run
    # gave 28.9, 30.7, 29.7 and 28.3° (SE 0.6-0.9°) at 5, 10, 20 and 30 %: no trend (p = 0.26),
    # 20 % within 0.8 ± 1.0° of 5 % (benches/experiments/time_step.py).
    sim.dt = p["time_step"] * sim.rayleigh_time()
    setup_output(sim, output, folder)

    series = {"time_s": [], "kinetic_energy_J": [], "phase": [], "angle_upper_deg": [], "angle_lower_deg": []}
    phase = ["settle"]

    def piles_now(s_):
        return _piles(s_.positions(), p, floor_z, grain_length, grain_thickness)

    def sample(s_):
        series["time_s"].append(s_.time)
        series["kinetic_energy_J"].append(s_.kinetic_energy())
        series["phase"].append(phase[0])
        # the piles form once the baffle is out: before, the angles mean nothing
        piles = piles_now(s_)[1] if phase[0] == "flow" else None
        for k in ("upper", "lower"):
            series[f"angle_{k}_deg"].append(piles[k]["angle_deg"] if piles else float("nan"))

    def save_series():
        if folder is not None:
            folder.write_csv("timeseries.csv", series)

    if folder is not None:
        folder.on_interrupt.append(save_series)
    rest_ke = 0.5 * created * p["rest_speed"] ** 2
    fall = math.sqrt(2.0 * (fill_top - floor_z) / 9.81)
    run_until(sim, fall, p["check_interval"], sample=sample, progress=progress)
    settled = run_until(sim, p["max_settle_time"], p["check_interval"], sample=sample, progress=progress,
                        stop=lambda s_: s_.kinetic_energy() < rest_ke)
    phase[0] = "baffle"
    t_open = sim.time
    baffle.velocity = (0.0, p["baffle_speed"], 0.0)
    run_until(sim, (depth + margin) / p["baffle_speed"], p["check_interval"], sample=sample, progress=progress)
    baffle.remove()
    phase[0] = "flow"
    run_until(sim, p["min_flow_time"], p["check_interval"], sample=sample, progress=progress)
    at_rest = run_until(sim, p["max_flow_time"], p["check_interval"], sample=sample, progress=progress,
                        stop=lambda s_: s_.kinetic_energy() < rest_ke)
    save_series()

    pos, m, r = sim.positions(), sim.masses(), sim.radii()
    x, z = pos[:, 0], pos[:, 2]
    (upper, lower), piles = piles_now(sim)
    outside = ~(upper | lower)
    fines = sim.fines_mass
    balance = float(m[upper].sum() + m[lower].sum() + m[outside].sum() + fines - created)
    if abs(balance) > 1e-9 * created:
        raise gd.SimulationError(f"repose: mass not conserved: {balance:.3e} kg of {created:.3e} kg unaccounted")
    angles = [piles[k]["angle_deg"] for k in ("upper", "lower")]
    result = {
        "angle_deg": float(np.mean(angles)),
        "angles_deg": angles,
        "piles": ["upper", "lower"],
        "angle_uncertainty_deg": float(math.sqrt(sum(pl["stderr_deg"] ** 2 for pl in piles.values())) / len(piles)),
        "angle_spread_deg": float(np.ptp(angles) / 2.0),
        "mass_created_kg": created,
        "mass_upper_kg": float(m[upper].sum()),
        "mass_lower_kg": float(m[lower].sum()),
        "mass_outside_kg": float(m[outside].sum()),
        "fines_mass_kg": float(fines),
        "mass_balance_kg": balance,
        "time_to_rest_s": float(sim.time - t_open),
        "settled_before_opening": bool(settled),
        "at_rest": bool(at_rest),
        "n_grains": int(len(ids)),
        "n_bodies_end": int(sim.count),
        "simulated_time_s": float(sim.time),
        "time_step_s": float(sim.dt),
        "quick_scale": p["quick_scale"],
        "grain_length_m": grain_length,
        "grain_thickness_m": grain_thickness,
        "seed": int(seed),
        "grain_fit": factory.fit_summary(),
    }
    if folder is not None:
        folder.write_checkpoint("end_state.ckpt", sim)
        folder.write_figure("side_view.png", _figure(p, x, z, r, piles, floor_z))
        folder.write_figure("history.png", _history_figure(series, t_open, rest_ke))
        folder.write_csv("surface_profiles.csv", {
            "pile": sum(([k] * len(pl["bins_x"]) for k, pl in piles.items()), []),
            "x_m": np.concatenate([pl["bins_x"] for pl in piles.values()]),
            "surface_z_m": np.concatenate([pl["bins_z"] for pl in piles.values()]),
            "in_fit": np.concatenate([pl["used"] for pl in piles.values()])})
    return result
