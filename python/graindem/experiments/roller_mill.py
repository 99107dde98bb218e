"""Roller milling (paper section 4.3): grains fed into the nip of two smooth rolls that turn
towards each other, broken by the Tavares model, and collected below.

The rolls (`roll_diameter`, axes along y at x = ±(R + gap/2), z = 0) are simulated over a slice
`roll_length` long between two cheek plates (y = ±length/2). The fast roll (x < 0) turns at
`fast_speed`, the slow one at fast_speed / `speed_ratio`, both drawing material down into the
nip. Grains drop in at `feed_rate` (mass flow into the slice) from a slot `feed_width` wide,
`feed_height` above the nip line, with downward speed `feed_speed` and random orientations,
until `grains` have been fed. Whatever falls `outlet_depth` below the nip line leaves through
the outlet: recorded (time, mass, volume-equivalent diameter, through the nip or around a
roll) and taken out of the run. The run ends once every grain has been fed and the mill is
empty, or at `max_duration` (what is still inside is then reported as hold-up).

The particles exert a torque τ on each roll about its axis; the drive supplies −τ·ω. The
drive energy is the trapezoid integral of that power over samples `sample_interval` apart;
divided by the mass that passed the nip it is the specific milling energy. Product sizes are
volume-equivalent diameters (a sieve passes a grain by its width, ~10 % less than that for
wheat); fines below the Tavares d_min leave the domain at breakage and pass every sieve from
d_min up (the finer sieves are reported as unknown, None).

With the paper's size effect (phi = 12.63) fragments of a few millimetres are all but
unbreakable (E50 at 2 mm ~ 1.8e7 J/kg): those larger than the gap are squeezed through it. And a
grain that meets the rolls end-on is held by its two small end spheres, whose Hertz strain
energy reaches the ~2 000-3 000 J/kg a grain needs to break only at overlaps near their radius.
Both are far outside what Hertz contact was made for; the engine's overlap guard
(`max_overlap`, by default here 1 contact radius where the engine's own is 0.5) stops a run that
goes beyond, and the result says so (`stopped_by`) with what had passed by then.

A sphere is drawn into the nip when the roll friction μ exceeds tan β, β the angle between
the line of the roll centres and the contact normal, cos β = (R + gap/2) / (R + d/2): the
classical nip condition of roll crushers (`nip_angle`, tested against the engine).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import graindem as gd
from graindem.experiments.config import Field, known_sections, quick_scale, read_section
from graindem.experiments.grains import random_orientations
from graindem.experiments.physics import SECTIONS
from graindem.experiments.running import read_run_sections, run_until, setup_output, start_run
from graindem.plotting import new_figure

__all__ = ["FIELDS", "SIEVES_MM", "Rolls", "add_rolls", "check", "draw_passing", "nip_angle", "run"]

FIELDS = {
    "roll_diameter": Field(dimension="length", unit="mm", min=1e-3, max=2.0, default=0.25),
    "roll_length": Field(dimension="length", unit="mm", min=1e-3, max=1.0, default=0.02,
                         help="the simulated slice of the rolls, between cheek plates"),
    "gap": Field(dimension="length", unit="mm", min=0.0, max=0.05, default=1.75e-3,
                 help="narrower gaps squeeze fragments the size effect leaves unbreakable (module doc)"),
    "fast_speed": Field(dimension="angular_speed", unit="rpm", min=0.0, max=1e4 * math.pi / 30, min_exclusive=True,
                        default=400 * math.pi / 30),
    "speed_ratio": Field(min=1.0, max=10.0, default=1.25, help="fast roll speed / slow roll speed"),
    "feed_rate": Field(dimension="mass_flow", unit="kg/h", min=1e-6, max=1e4, min_exclusive=True,
                       default=10.0 / 3600.0, help="into the simulated slice"),
    "grains": Field(kind="integer", min=1, max=100000, default=30),
    "feed_width": Field(dimension="length", unit="mm", min=0.0, max=0.5, default=6e-3),
    "feed_height": Field(dimension="length", unit="mm", min=1e-3, max=1.0, default=45e-3,
                         help="above the nip line; the rolls must be feed_width + a grain apart there"),
    "feed_speed": Field(dimension="speed", unit="m/s", min=0.0, max=50.0, default=1.5,
                        help="downward, as a feed roll throws the grains"),
    "outlet_depth": Field(dimension="length", unit="mm", min=1e-3, max=1.0, default=15e-3,
                          help="below the nip line"),
    "max_overlap": Field(min=0.05, max=1.0, default=1.0,
                         help="overlap, as a fraction of the smaller contact radius, at which the engine "
                              "stops the run (its guard; fragments larger than the gap are squeezed)"),
    "max_duration": Field(dimension="time", unit="s", min=1e-4, max=1e3, default=2.0),
    "sample_interval": Field(dimension="time", unit="ms", min=1e-7, max=1.0, default=2e-5),
}
QUICK_DEFAULT = 0.25   # quick: a quarter of the grains
SIEVES_MM = (0.125, 0.18, 0.25, 0.355, 0.5, 0.71, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6)   # ISO 565 R 20/3


def _read(config: dict) -> dict:
    known_sections(config, SECTIONS | {"mill", "grains", "output"})
    p = read_section(config, "mill", FIELDS)
    r, h = 0.5 * p["roll_diameter"], p["feed_height"]
    if h >= r:
        raise ValueError(f"mill.feed_height = {h * 1e3:g} mm reaches above the rolls; allowed: below their "
                         f"radius, {r * 1e3:g} mm")
    p["opening_at_feed"] = p["gap"] + 2.0 * (r - math.sqrt(r * r - h * h))
    if p["sample_interval"] > p["max_duration"]:
        raise ValueError(f"mill.sample_interval = {p['sample_interval'] * 1e3:g} ms is longer than mill.max_duration "
                         f"({p['max_duration']:g} s); allowed: at most the duration")
    s = quick_scale(config, QUICK_DEFAULT)
    p["grains"] = max(1, int(round(p["grains"] * s)))
    p["quick_scale"] = s
    return p


def _check_slot(p: dict, factory) -> None:
    """The slot and the longest grain fit between the rolls at the feed height."""
    longest = factory.max_length()
    if longest > p["roll_length"]:
        raise ValueError(f"mill.roll_length = {p['roll_length'] * 1e3:g} mm is shorter than the longest grain "
                         f"({longest * 1e3:.3g} mm); allowed: at least the grain length")
    if p["feed_width"] + longest > p["opening_at_feed"]:
        raise ValueError(f"mill.feed_height = {p['feed_height'] * 1e3:g} mm: the rolls are "
                         f"{p['opening_at_feed'] * 1e3:.3g} mm apart there, less than mill.feed_width "
                         f"({p['feed_width'] * 1e3:g} mm) plus the longest grain ({longest * 1e3:.3g} mm); "
                         "allowed: a feed height where they fit (higher), or a narrower slot")


def nip_angle(roll_radius: float, gap: float, diameter: float) -> float:
    """β (rad) at which a sphere of `diameter` first touches both rolls; 0 if it fits the gap."""
    if diameter <= gap:
        return 0.0
    return math.acos((roll_radius + 0.5 * gap) / (roll_radius + 0.5 * diameter))


@dataclass(frozen=True)
class Rolls:
    """The two rolls of a mill and what they turn at: fast (x < 0) and slow (x > 0)."""

    fast: gd.Wall
    slow: gd.Wall
    omega_fast: float
    omega_slow: float
    radius: float
    centre_x: float

    def loads(self) -> dict:
        """Separating force (N, pushing each roll away from the nip), torque about each axis
        against its turning (N m) and the drive power (W) of each roll, now."""
        # The fast roll turns about +y, the slow one about -y.
        tf, ts = -float(self.fast.torque[1]), float(self.slow.torque[1])
        return {"force_fast_N": -float(self.fast.force[0]), "force_slow_N": float(self.slow.force[0]),
                "torque_fast_Nm": tf, "torque_slow_Nm": ts,
                "power_fast_W": tf * self.omega_fast, "power_slow_W": ts * self.omega_slow}


def add_rolls(sim: gd.Simulation, roll_diameter: float, roll_length: float, gap: float, fast_speed: float,
              speed_ratio: float, material: gd.Material) -> Rolls:
    """Two rolls (axes along y, the nip at the origin) turning down into the nip, between cheek plates."""
    r = 0.5 * roll_diameter
    c = r + 0.5 * gap
    half = 0.5 * roll_length
    walls = []
    for x, omega in ((-c, fast_speed), (c, -fast_speed / speed_ratio)):
        wall = sim.add_cylinder((x, -half, 0.0), (0.0, 1.0, 0.0), r, roll_length, material)
        wall.set_rotation((x, 0.0, 0.0), (0.0, omega, 0.0))
        walls.append(wall)
    sim.add_plane((0.0, -half, 0.0), (0.0, 1.0, 0.0), material)
    sim.add_plane((0.0, half, 0.0), (0.0, -1.0, 0.0), material)
    return Rolls(walls[0], walls[1], fast_speed, fast_speed / speed_ratio, r, c)


class _Feed:
    """Drops grains into the slot above the nip at the feed rate, where they clear the others."""

    def __init__(self, sim, factory, physics, p, rng):
        self.sim, self.factory, self.material, self.p, self.rng = sim, factory, physics.wheat, p, rng
        self.fed: dict[int, float] = {}     # grain id -> mass
        self.fed_mass = 0.0
        self.sizes: list[float] = []        # volume-equivalent diameters of the grains fed
        self.thickness: list[float] = []    # and their thicknesses
        # a grain that found no room waits for the next sample: drawing a new one instead would
        # favour the small grains of a sampled batch
        self.pending = None

    @property
    def done(self) -> bool:
        return len(self.fed) >= self.p["grains"]

    def top_up(self, t: float) -> None:
        """Adds the grains due by time t (mass fed up to feed_rate · t), one attempt each."""
        p = self.p
        while not self.done and self.fed_mass <= p["feed_rate"] * t:
            grain = self.pending if self.pending is not None else self.factory.next(self.rng)
            half_span = max(0.0, 0.5 * p["roll_length"] - grain.radius)
            centre = (self.rng.uniform(-0.5, 0.5) * p["feed_width"], self.rng.uniform(-half_span, half_span), p["feed_height"])
            if not self._clear(centre, grain.radius):
                self.pending = grain
                return
            self.pending = None
            q = random_orientations(self.rng, 1)[0]
            gid = grain.add(self.sim, centre, self.material, orientation=tuple(q))
            self.sim.set_body_state(gid, velocity=(0.0, 0.0, -p["feed_speed"]))
            mass = float(self.sim.masses()[self.sim.ids() == gid][0])
            self.fed[gid] = mass
            self.fed_mass += mass
            self.sizes.append(float((6.0 * grain.volume / math.pi) ** (1.0 / 3.0)))
            self.thickness.append(2.0 * grain.half_thickness)

    def _clear(self, centre, radius) -> bool:
        pos, rad = self.sim.positions(), self.sim.radii()
        if not len(pos):
            return True
        # bounding spheres: a clump reaches no further than its half-length from its centre
        reach = np.maximum(rad, 0.5 * self.factory.max_length())
        return bool(np.all(np.linalg.norm(pos - np.asarray(centre), axis=1) >= radius + reach))


def _passing(sizes_mm, masses, fines: float, total: float, d_min_mm: float) -> list[float | None]:
    """Cumulative mass fraction passing each sieve of SIEVES_MM; None at the sieves finer than
    d_min when there are fines (they are only known to lie below d_min)."""
    sizes_mm, masses = np.asarray(sizes_mm, float), np.asarray(masses, float)
    return [None if fines > 0 and s < d_min_mm else float((masses[sizes_mm < s].sum() + fines) / total)
            for s in SIEVES_MM]


def _quantile_mm(sizes_mm, masses, fines: float, d_min_mm: float, q: float) -> float | None:
    """Size (mm) below which a share q of the mass lies: the cumulative curve through each
    body's size at the mass below it plus half its own (one body is its own median), with the
    fines (if any) all below d_min; linear in log size between those points, held at the ends."""
    order = np.argsort(sizes_mm)
    d, m = np.asarray(sizes_mm, float)[order], np.asarray(masses, float)[order]
    total = m.sum() + fines
    if total <= 0:
        return None
    share, size = (fines + np.cumsum(m) - 0.5 * m) / total, d
    if fines > 0:
        share, size = np.concatenate([[fines / total], share]), np.concatenate([[d_min_mm], d])
    return float(np.exp(np.interp(q, share, np.log(size))))


def check(config: dict) -> None:
    """Refuses, without simulating, a config `run` would refuse before it starts (the same messages)."""
    p = _read(config)
    _check_slot(p, read_run_sections(config)[1])


def run(config: dict, seed: int = 0, folder=None, progress: bool = False) -> dict:
    p = _read(config)
    physics, factory, output, rng, sim = start_run(config, seed, folder, "mill", p)
    _check_slot(p, factory)
    sim.max_overlap_fraction = p["max_overlap"]
    rolls = add_rolls(sim, p["roll_diameter"], p["roll_length"], p["gap"], p["fast_speed"], p["speed_ratio"], physics.wall)
    feed = _Feed(sim, factory, physics, p, rng)
    feed.top_up(0.0)
    setup_output(sim, output, folder)

    series = {"time_s": [], **{k: [] for k in ("force_fast_N", "force_slow_N", "torque_fast_Nm", "torque_slow_Nm",
                                                "power_fast_W", "power_slow_W")}}
    product = {"time_s": [], "id": [], "mass_kg": [], "diameter_mm": [], "route": [], "fed_grain": []}

    def sample(s):
        series["time_s"].append(s.time)
        for k, v in rolls.loads().items():
            series[k].append(v)
        pos = s.positions()
        out = pos[:, 2] < -p["outlet_depth"]
        if out.any():
            ids, masses, sizes = s.ids()[out], s.masses()[out], 2e3 * s.radii()[out]
            through = np.abs(pos[out, 0]) < rolls.centre_x
            for i, m, d, t in zip(ids.tolist(), masses.tolist(), sizes.tolist(), through.tolist()):
                product["time_s"].append(s.time)
                product["id"].append(i)
                product["mass_kg"].append(m)
                product["diameter_mm"].append(d)
                product["route"].append("nip" if t else "around")
                product["fed_grain"].append(i in feed.fed)
            s.remove_bodies(ids)
        feed.top_up(s.time)

    def stop(s) -> bool:
        return feed.done and s.count == 0

    def save():
        if folder is not None:
            folder.write_csv("roll_loads.csv", series)
            folder.write_csv("product.csv", product)

    if folder is not None:
        folder.on_interrupt.append(save)
    sample(sim)   # the loads at the start, where the energy's integral begins
    stopped_by = None
    try:
        emptied = run_until(sim, p["max_duration"], p["sample_interval"], stop=stop, sample=sample,
                            progress=progress, label="roller mill")
    except gd.SimulationError as exc:
        # Fragments the model cannot break again (the size effect makes small ones very strong)
        # and larger than the gap are squeezed until the engine's overlap guard stops the run:
        # reported with what had passed by then, not hidden.
        emptied, stopped_by = False, str(exc)
    save()
    result = _result(sim, p, rolls, feed, series, product, emptied, seed, factory, folder)
    return {**result, "stopped_by": stopped_by}


def _sizes(sizes_mm, masses, fines: float, d_min_mm: float) -> dict:
    """Passing at SIEVES_MM, d50 and d90 of bodies (and fines below d_min) by mass."""
    total = float(np.sum(masses)) + fines
    if total <= 0:
        return {"passing": None, "d50_mm": None, "d90_mm": None}
    return {"passing": _passing(sizes_mm, masses, fines, total, d_min_mm),
            "d50_mm": _quantile_mm(sizes_mm, masses, fines, d_min_mm, 0.5),
            "d90_mm": _quantile_mm(sizes_mm, masses, fines, d_min_mm, 0.9)}


def _loads(series: dict) -> dict:
    """Drive energy (trapezoids over the samples), and forces and power while the rolls carry
    material: from the first loaded sample to the last."""
    t = np.array(series["time_s"])
    power = np.array(series["power_fast_W"]) + np.array(series["power_slow_W"])
    fast, slow = np.array(series["force_fast_N"]), np.array(series["force_slow_N"])
    energy = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    loaded = np.flatnonzero(fast + slow > 0.0)
    if not loaded.size:
        return {"drive_energy_J": energy, "loaded_s": 0.0, "mean_power_W": None, "peak_force_N": None,
                "mean_force_fast_N": None, "mean_force_slow_N": None}
    w = slice(loaded[0], loaded[-1] + 1)
    return {"drive_energy_J": energy, "loaded_s": float(t[loaded[-1]] - t[loaded[0]]),
            "mean_power_W": float(power[w].mean()), "peak_force_N": float(max(fast.max(), slow.max())),
            "mean_force_fast_N": float(fast[w].mean()), "mean_force_slow_N": float(slow[w].mean())}


def _result(sim, p, rolls, feed, series, product, emptied, seed, factory, folder) -> dict:
    mass, size = np.array(product["mass_kg"]), np.array(product["diameter_mm"])
    nip = np.array(product["route"], dtype=object) == "nip"
    fines = float(sim.fines_mass)
    through = float(mass[nip].sum()) + fines
    holdup = float(sim.masses().sum())
    events = sim.breakage_events()
    broken = set(events["parent_id"].astype(int).tolist()) & set(feed.fed)
    # the fines lie below the smallest fragment the Tavares model keeps
    tavares = feed.material.breakage
    d_min_mm = 1e3 * tavares.d_min if tavares is not None else 0.0
    fed = _sizes(1e3 * np.array(feed.sizes), list(feed.fed.values()), 0.0, d_min_mm)
    out = _sizes(size[nip], mass[nip], fines, d_min_mm)
    loads = _loads(series)
    energy = loads["drive_energy_J"]
    # J/kg over the fines alone would say nothing of milling: none when no body passed the nip
    per_kg = energy / through if nip.any() else None
    result = {
        "grains_fed": len(feed.fed), "feed_mass_kg": feed.fed_mass, "emptied": bool(emptied),
        "duration_s": float(sim.time),
        "product_mass_kg": float(mass.sum()) + fines, "through_nip_kg": through,
        "around_rolls_kg": float(mass[~nip].sum()), "holdup_kg": holdup, "fines_kg": fines,
        "mass_balance_kg": float(mass.sum() + fines + holdup - feed.fed_mass),
        "grains_broken": len(broken), "broken_fraction": len(broken) / max(1, len(feed.fed)),
        "breakage_events": int(len(events)), "mean_t10": float(events["t10"].mean()) if len(events) else None,
        "sieves_mm": list(SIEVES_MM), "feed_passing": fed["passing"], "product_passing": out["passing"],
        "feed_d50_mm": fed["d50_mm"], "product_d50_mm": out["d50_mm"], "product_d90_mm": out["d90_mm"],
        "reduction_ratio": fed["d50_mm"] / out["d50_mm"] if out["d50_mm"] else None,
        **loads,
        "specific_energy_J_per_kg": per_kg,
        "specific_energy_kWh_per_t": per_kg / 3.6e3 if per_kg is not None else None,
        "roll_surface_speed_fast_m_per_s": rolls.omega_fast * rolls.radius,
        "roll_surface_speed_slow_m_per_s": rolls.omega_slow * rolls.radius,
        # a grain lying flat meets both rolls by its thickness
        "nip_angle_mean_grain_deg": math.degrees(nip_angle(rolls.radius, p["gap"], float(np.mean(feed.thickness)))),
        "time_step_s": float(sim.dt), "seed": int(seed), "grain_fit": factory.fit_summary(),
    }
    if folder is not None:
        folder.write_figure("size_distribution.png", _psd_figure(result))
        folder.write_figure("roll_loads.png", _loads_figure(series))
    return result


def draw_passing(ax, sieves_mm, feed_passing, products: dict) -> None:
    """The feed's and each product's (label -> passing) cumulative mass fraction passing at the
    sieves (mm), on a log axis. A product without a distribution (None) is not drawn, nor are
    its sieves finer than d_min (None)."""
    ax.semilogx(sieves_mm, np.array(feed_passing, float), "k--o", ms=3, label="feed")
    for label, passing in products.items():
        if passing is not None:
            ax.semilogx(sieves_mm, np.array(passing, float), "-o", ms=3, lw=0.9, label=label)
    ax.minorticks_off()
    ax.set_xticks(sieves_mm, [f"{d:g}" for d in sieves_mm], rotation=45)
    ax.set_xlabel("sieve size (mm, volume-equivalent diameter)")
    ax.set_ylabel("cumulative mass fraction passing")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7)


def _psd_figure(result: dict):
    fig, (ax,) = new_figure(size=(6, 4))
    draw_passing(ax, result["sieves_mm"], result["feed_passing"], {"product (through the nip)": result["product_passing"]})
    return fig


def _loads_figure(series: dict):
    fig, (a, b) = new_figure(1, 2, (6, 2.5), sharex=True)
    t = 1e3 * np.array(series["time_s"])
    a.plot(t, series["force_fast_N"], label="fast roll")
    a.plot(t, series["force_slow_N"], label="slow roll")
    a.set_ylabel("separating force (N)")
    a.legend()
    b.plot(t, np.array(series["power_fast_W"]) + np.array(series["power_slow_W"]), "k-")
    b.set_xlabel("time (ms)")
    b.set_ylabel("drive power (W)")
    return fig
