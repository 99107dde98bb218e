"""Drop-weight repeated impact (paper section 2.6.2, Eq 13-14).

Each grain of the population lies flat on the plate, far enough from the others not to
interact, under its own steel ball. Every drop restarts the ball just above the grain with the
free-fall speed √(2 g H) (the fall itself is not simulated: nothing acts on it in the air),
runs `impact_time`, then puts the grain back at rest, as the operator does, and checks the
breakage log. A grain that broke is done; its ball is parked on the plate. Per drop, what the
grain absorbed is the ball's kinetic energy lost in the impact per kg of grain (contact damping
included), next to Eq 13-14's Ek = m_b v0² e / (2 m0) with e from Eq 7 (the grain's share by
stiffness) and the energy the engine's breakage log records at fracture.
"""
from __future__ import annotations

import math

import numpy as np

import graindem as gd
from graindem.experiments.config import Field, known_sections, quick_scale, read_section
from graindem.experiments.physics import SECTIONS
from graindem.experiments.running import read_run_sections, run_until, setup_output, start_run
from graindem.lab.drop_weight import collision_energy_ratio, impact_energy, plane_strain_modulus
from graindem.plotting import new_figure

__all__ = ["FIELDS", "check", "run"]

FIELDS = {
    "ball_mass": Field(dimension="mass", unit="g", min=1e-6, max=10.0, default=0.032),
    "ball_density": Field(dimension="density", unit="kg/m^3", min=100.0, max=30000.0, default=7850.0),
    "drop_height": Field(dimension="length", unit="mm", min=1e-4, max=10.0, default=0.03),
    "grains": Field(kind="integer", min=1, max=10000, default=20),
    "max_impacts": Field(kind="integer", min=1, max=10000, default=20),
    "impact_time": Field(dimension="time", unit="ms", min=1e-5, max=1.0, default=1.5e-3),
    "start_gap": Field(dimension="length", unit="mm", min=0.0, max=0.01, default=0.05e-3),
}
QUICK_DEFAULT = 0.25   # quick: a quarter of the grains and of the impact limit


def _read(config: dict) -> dict:
    known_sections(config, SECTIONS | {"drop_weight", "grains", "output"})
    p = read_section(config, "drop_weight", FIELDS)
    s = quick_scale(config, QUICK_DEFAULT)
    p["grains"] = max(1, int(round(p["grains"] * s)))
    p["max_impacts"] = max(1, int(round(p["max_impacts"] * s)))
    p["quick_scale"] = s
    return p


def check(config: dict) -> None:
    """Refuses, without simulating, a config `run` would refuse before it starts (the same messages)."""
    _read(config)
    read_run_sections(config)


def run(config: dict, seed: int = 0, folder=None, progress: bool = False) -> dict:
    p = _read(config)
    physics, factory, output, rng, sim = start_run(config, seed, folder, "drop_weight", p)
    w = physics.wall
    ball_mat = gd.Material("ball", p["ball_density"], w.shear_modulus, w.poisson)
    sim.set_interaction(physics.wheat, ball_mat, **physics.wheat_wall)
    sim.set_interaction(ball_mat, w, restitution=0.5, friction=0.3)
    sim.set_interaction(ball_mat, ball_mat, restitution=0.5, friction=0.3)
    r_ball = (3.0 * p["ball_mass"] / (4.0 * math.pi * p["ball_density"])) ** (1.0 / 3.0)
    pitch = 4.0 * r_ball
    grains, gids, balls, homes = [], [], [], []
    for k in range(p["grains"]):
        g = factory.next(rng)
        home = np.array([(k % 10) * pitch, (k // 10) * pitch, g.half_thickness])
        gids.append(g.add(sim, home, physics.wheat))
        grains.append(g)
        homes.append(home)
        # parked on the plate beside its grain until the first drop
        balls.append(sim.add_sphere((home[0] + 0.5 * pitch, home[1] + 0.5 * pitch, r_ball), r_ball, ball_mat))
    masses = dict(zip(sim.ids().tolist(), sim.masses().tolist()))
    created = float(sim.masses().sum())
    grain_mass = np.array([masses[i] for i in gids])
    sim.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), w)
    setup_output(sim, output, folder)

    v0 = math.sqrt(2.0 * 9.81 * p["drop_height"])
    kp = plane_strain_modulus(physics.wheat.young, physics.wheat.poisson)
    ks = plane_strain_modulus(w.young, w.poisson)
    e_ratio = collision_energy_ratio(kp, ks)
    impacts = [None] * len(gids)
    absorbed = []
    rows = {"impact": [], "grain": [], "absorbed_J_per_kg": []}

    def save_rows():
        if folder is not None:
            folder.write_csv("impacts.csv", rows)

    if folder is not None:
        folder.on_interrupt.append(save_rows)
    broken_parents: set[int] = set()
    for n in range(1, p["max_impacts"] + 1):
        active = [k for k in range(len(gids)) if impacts[k] is None]
        if not active:
            break
        for k in active:
            g, home = grains[k], homes[k]
            sim.set_body_state(gids[k], position=home, velocity=(0, 0, 0), angular_velocity=(0, 0, 0))
            top = home[2] + g.half_thickness
            sim.set_body_state(balls[k], position=(home[0], home[1], top + r_ball + p["start_gap"]),
                               velocity=(0.0, 0.0, -v0), angular_velocity=(0, 0, 0))
        run_until(sim, p["impact_time"], p["impact_time"], progress=False)
        vel = dict(zip(sim.ids().tolist(), map(tuple, sim.velocities())))
        events = sim.breakage_events()
        broke_now = set(events["parent_id"].astype(int).tolist()) - broken_parents
        broken_parents |= broke_now
        for k in active:
            vb = np.array(vel[balls[k]])
            lost = 0.5 * p["ball_mass"] * (v0**2 - float(vb @ vb))
            absorbed.append(lost / grain_mass[k])
            rows["impact"].append(n)
            rows["grain"].append(k)
            rows["absorbed_J_per_kg"].append(lost / grain_mass[k])
            if gids[k] in broke_now:
                impacts[k] = n
                home = homes[k]
                sim.set_body_state(balls[k], position=(home[0] + 0.5 * pitch, home[1] + 0.5 * pitch, r_ball),
                                   velocity=(0, 0, 0), angular_velocity=(0, 0, 0))
        if progress:
            done = sum(i is not None for i in impacts)
            print(f"drop-weight: impact {n}/{p['max_impacts']}, {done}/{len(gids)} grains broken", flush=True)
    save_rows()
    n_done = max((i for i in impacts if i is not None), default=0)
    # unbroken grains stay in the denominator (censored at the impact limit)
    numbers = np.arange(1, p["max_impacts"] + 1)
    probability = [sum(i is not None and i <= n for i in impacts) / len(impacts) for n in numbers]
    balance = float(sim.masses().sum() + sim.fines_mass - created)
    ek = [impact_energy(p["ball_mass"], p["drop_height"], float(m), g=9.81, e=e_ratio) for m in grain_mass]
    events = sim.breakage_events()
    result = {
        "impacts_to_fracture": impacts,
        "breakage_probability": probability,
        "impact_energy_J_per_kg": float(np.mean(ek)),
        "impact_energy_e1_J_per_kg": float(np.mean([x / e_ratio for x in ek])),
        "collision_energy_ratio": e_ratio,
        "absorbed_J_per_kg": float(np.mean(absorbed)) if absorbed else None,
        "absorbed_at_fracture_J_per_kg": events["absorbed_energy"].astype(float).tolist(),
        "n_grains": len(gids), "max_impacts": p["max_impacts"], "last_breaking_impact": n_done,
        "ball_radius_m": r_ball, "impact_speed_m_per_s": v0,
        "mass_balance_kg": balance, "time_step_s": float(sim.dt), "seed": int(seed),
        "grain_fit": factory.fit_summary(),
    }
    if folder is not None:
        fig, (ax,) = new_figure()
        ax.step(numbers, probability, where="post")
        ax.set_xlabel("impact number")
        ax.set_ylabel("probability of breakage")
        ax.set_ylim(0, 1)
        folder.write_figure("breakage_probability.png", fig)
    return result
