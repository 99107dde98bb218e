"""Benchmark (not a test): what the repose test's time step costs in accuracy and buys in speed.

Four parts, each with the paper's wheat (Table 7 parameters, 5-sphere grains):

1. Collisions. A grain dropped on the wall plane and two grains meeting head-on, at 0.2, 1 and
   3 m/s, in random orientations with random spins; each run at 2 % of the Rayleigh time (the
   reference) and at the fractions compared. Error: the largest difference of the grains'
   velocities and of their spins times the half-length, from the reference's, after the last
   contact, over the impact speed. A clump's impact is several sphere contacts in turn, so its
   outcome is sensitive: the error is not a restitution error but how far the whole outcome moves.
2. A sphere's impacts. The grain's largest sphere on the wall plane, no spin, at 0.2 and 1 m/s,
   averaged over 8 starting gaps (where in a step the contact begins): head-on, the steps in
   contact and the restitution; at 45°, with and without rolling friction, the friction impulse
   against the reference's and the speed along the wall after the bounce.
3. `--rested`: the paper's repose run (seed 0, 20 %) to rest, its end state then continued at
   each fraction: for 0.5 s as it is (do the piles' angles creep?), and tilted at 20°/s about
   y, one way and the other (gravity turned: the tilt at which each pile avalanches).
4. `--seeds N`: the paper's repose run for seeds 0 … N−1 at each fraction, two runs at a time on
   one thread each (the pairs of a seed side by side, so that both see the machine alike):
   angles, steps and wall time. Granular flow is chaotic, so the piles of two time steps are
   two samples, and only the seeds' means compare. `--no-rolling-friction` sets μr = 0 for
   both contacts, to see whether the trend goes with the rolling friction.

    python benches/experiments/time_step.py [--fractions 0.2 0.3] [--rested] [--seeds 0] [--no-rolling-friction]
"""
from __future__ import annotations

import argparse
import functools
import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

CONFIG = Path(__file__).resolve().parents[2] / "examples/zhoumai22/experiments/repose.toml"
REFERENCE = 0.02
SPEEDS = (0.2, 1.0, 3.0)
CASES_PER_SPEED = 6


@functools.cache
def paper_wheat():
    """The paper config's physics, its grain and the grain's length."""
    from graindem.experiments.config import load_config
    from graindem.experiments.grains import GrainFactory
    from graindem.experiments.physics import read_physics

    cfg = load_config(CONFIG)
    factory = GrainFactory(cfg)
    return read_physics(cfg), factory.next(np.random.default_rng(0)), factory.max_length()


def collision(kind: str, v0: float, q, w, fraction: float) -> np.ndarray:
    """Velocities and spins × half-length of the grains after a collision at `v0`."""
    import graindem as gd

    physics, grain, length = paper_wheat()
    sim = gd.Simulation(gravity=(0.0, 0.0, 0.0), seed=0)
    physics.apply(sim)
    gap = 0.2e-3
    if kind == "wall":
        sim.add_plane((0, 0, 0), (0, 0, 1), physics.wall)
        starts = [((0, 0, 0.5 * length + gap), -v0)]
    else:
        # off-centre, so the grains also turn each other
        starts = [((0, 0, 0), 0.5 * v0), ((0.3e-3, 0.5e-3, length + gap), -0.5 * v0)]
    for k, (centre, vz) in enumerate(starts):
        body = grain.add(sim, centre, physics.wheat, tuple(q[k]))
        sim.set_body_state(body, velocity=(0, 0, vz), angular_velocity=tuple(w[k]))
    sim.dt = fraction * sim.rayleigh_time()
    # the approach (the gap, and a tilted grain's reach) at the closing speed, then free flight
    sim.run(steps=int(((2 * gap + length) / v0 + 2e-3) / sim.dt))
    return np.concatenate([sim.velocities().ravel(), sim.angular_velocities().ravel() * 0.5 * length])


def collisions(fractions: list[float]) -> None:
    from graindem.experiments.grains import random_orientations

    rng = np.random.default_rng(1)
    half_length = 0.5 * paper_wheat()[2]
    print(f"collision errors against {REFERENCE:.0%} of the Rayleigh time, {CASES_PER_SPEED} cases each: median (largest)")
    print("case  speed   " + "  ".join(f"{f:>15.0%}" for f in fractions))
    for kind in ("wall", "pair"):
        for v0 in SPEEDS:
            errors = []
            for _ in range(CASES_PER_SPEED):
                q = random_orientations(rng, 2)
                w = rng.normal(size=(2, 3)) * 0.3 * v0 / half_length
                ref = collision(kind, v0, q, w, REFERENCE)
                errors.append([np.abs(collision(kind, v0, q, w, f) - ref).max() / v0 for f in fractions])
            e = np.array(errors)
            cells = "  ".join(f"{m:6.2%} ({x:6.2%})" for m, x in zip(np.median(e, 0), e.max(0)))
            print(f"{kind:5} {v0:4.1f} m/s  {cells}")


def sphere_impact(v0: float, along: float, fraction: float, gap: float, rolling: bool) -> np.ndarray:
    """The grain's largest sphere on the wall plane at `v0` down and `along` along it, no spin:
    steps in contact, friction impulse (N s), restitution, speed along the wall after."""
    import graindem as gd

    physics, grain, _ = paper_wheat()
    r = float(grain.clump.spheres[:, 3].max())
    sim = gd.Simulation(gravity=(0.0, 0.0, 0.0), seed=0)
    physics.apply(sim)
    if not rolling:
        sim.set_interaction(physics.wheat, physics.wall, **{**physics.wheat_wall, "rolling_friction": 0.0})
    wall = sim.add_plane((0, 0, 0), (0, 0, 1), physics.wall)
    sim.add_sphere((0, 0, r + gap), r, physics.wheat, velocity=(along, 0, -v0))
    sim.dt = fraction * sim.rayleigh_time()
    sim.run(steps=int(gap / v0 / sim.dt) - 2)
    steps, impulse, apart = 0, 0.0, 0
    while apart < 3 or steps == 0:
        sim.run(steps=1)
        f = wall.force
        touching = f[2] != 0.0
        steps, apart = steps + touching, 0 if touching else apart + 1
        impulse += f[0] * sim.dt
    v = sim.velocities()[0]
    return np.array([steps, impulse, v[2] / v0, v[0]])


def sphere_impacts(fractions: list[float]) -> None:
    gaps = np.linspace(0.2e-3, 0.5e-3, 8, endpoint=False)

    def over_gaps(v0: float, along: float, rolling: bool) -> dict:
        """sphere_impact's figures at the reference and each fraction, each the mean over the gaps."""
        return {f: np.mean([sphere_impact(v0, along, f, g, rolling) for g in gaps], axis=0) for f in [REFERENCE, *fractions]}

    print(f"a sphere on the wall, mean over {gaps.size} starting gaps (where in a step the contact begins); "
          f"against {REFERENCE:.0%} of the Rayleigh time")
    for v0 in (0.2, 1.0):
        print(f"head-on {v0:3.1f} m/s: steps in contact, restitution  " + ";  ".join(
            f"{f:.0%}: {x[0]:.1f}, {x[2]:.4f}" for f, x in over_gaps(v0, 0.0, True).items()))
    for rolling in (True, False):
        for v0 in (0.2, 1.0):
            rows = over_gaps(v0, v0, rolling)
            ref = rows[REFERENCE][1]
            print(f"45°, {'rolling friction' if rolling else 'no rolling friction'}, {v0:3.1f} m/s: friction impulse "
                  "against the reference's, speed along the wall after  " + ";  ".join(
                      f"{f:.0%}: {x[1] / ref - 1:+.2%}, {x[3]:.4f} m/s" for f, x in rows.items()))


def rested(fractions: list[float]) -> None:
    import tempfile

    import graindem as gd
    from graindem.experiments import run_experiment
    from graindem.experiments.config import load_config
    from graindem.experiments.repose import pile_angles

    cfg = load_config(CONFIG)
    cfg.pop("output", None)

    with tempfile.TemporaryDirectory() as tmp:
        r = run_experiment("repose", cfg, seed=0, out_dir=tmp)
        state = Path(tmp) / "end_state.ckpt"

        def angles(sim):
            a = pile_angles(sim.positions(), cfg, r["grain_length_m"], r["grain_thickness_m"])
            return a["upper"], a["lower"]

        print(f"rested pile (seed 0, 20 %): {r['angles_deg'][0]:.2f}° and {r['angles_deg'][1]:.2f}°")
        for f in fractions:
            sim = gd.Simulation.load(state)
            sim.dt = f * sim.rayleigh_time()
            start = sim.positions().copy()
            sim.run(duration=0.5)
            moved = np.percentile(np.linalg.norm(sim.positions() - start, axis=1), [50, 99]) * 1e6
            after = angles(sim)
            tilts = [tilt_to_avalanche(gd.Simulation.load(state), f, side) for side in (1.0, -1.0)]
            print(f"{f:.0%}: after 0.5 s {after[0]:.2f}° and {after[1]:.2f}°, grains moved {moved[0]:.2f} µm "
                  f"(median), {moved[1]:.0f} µm (99th percentile); tilted at 20°/s, the kinetic energy passes "
                  f"½M(10 mm/s)² at {tilts[0]:.2f}° toward the slot (the upper pile steepens), {tilts[1]:.2f}° away")


def tilt_to_avalanche(sim, fraction: float, side: float, rate: float = 20.0, speed: float = 0.01) -> float:
    """The tilt (deg), turned at `rate` deg/s about y toward +x (side 1) or −x, at which the
    kinetic energy first exceeds ½M·speed² (checked every ms); NaN if not by 20°."""
    sim.dt = fraction * sim.rayleigh_time()
    threshold = 0.5 * float(sim.masses().sum()) * speed**2
    t0, every = sim.time, 1e-3
    while (tilt := rate * (sim.time - t0)) <= 20.0:
        a = np.radians(tilt) * side
        sim.gravity = (9.81 * np.sin(a), 0.0, -9.81 * np.cos(a))
        sim.run(duration=every)
        if sim.kinetic_energy() > threshold:
            return tilt
    return float("nan")


def repose_run(job: tuple[int, float, bool]) -> dict:
    import graindem as gd
    from graindem.experiments import repose
    from graindem.experiments.config import load_config

    seed, fraction, rolling = job
    cfg = load_config(CONFIG)
    cfg["repose"]["time_step"] = fraction
    cfg.pop("output", None)
    if not rolling:
        for pair in ("wheat_wheat", "wheat_wall"):
            cfg["contact"][pair]["rolling_friction"] = 0.0
    plain = gd.Simulation.__init__

    def one_thread(self, *args, **kwargs):
        plain(self, *args, **kwargs)
        self.threads = 1

    gd.Simulation.__init__ = one_thread
    start = time.perf_counter()
    r = repose.run(cfg, seed=seed)
    return {"seed": seed, "fraction": fraction, "angle_deg": r["angle_deg"], "angles_deg": r["angles_deg"],
            "steps": round(r["simulated_time_s"] / r["time_step_s"]), "time_to_rest_s": r["time_to_rest_s"],
            "at_rest": r["at_rest"], "wall_s": time.perf_counter() - start}


def repose_seeds(fractions: list[float], seeds: int, rolling: bool) -> None:
    jobs = [(s, f, rolling) for s in range(seeds) for f in fractions]
    # spawned, not forked: the collisions started the engine's threads in this process, and a
    # fork copies no thread (the engine refuses to run in such a child)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = []
        for r in pool.map(repose_run, jobs):
            print(json.dumps(r), flush=True)
            results.append(r)
    base = [r for r in results if r["fraction"] == fractions[0]]
    for f in fractions:
        rs = [r for r in results if r["fraction"] == f]
        a = np.array([r["angle_deg"] for r in rs])
        sd = a.std(ddof=1) if a.size > 1 else float("nan")
        steps, wall = sum(r["steps"] for r in rs), sum(r["wall_s"] for r in rs)
        ratio = wall / sum(r["wall_s"] for r in base)
        print(f"{f:.0%} of Rayleigh: angle {a.mean():.2f} ± {sd / np.sqrt(a.size):.2f}° (seed SD "
              f"{sd:.2f}°, n = {a.size}), {steps} steps, {wall:.0f} s of runs ({ratio:.2f}× the first's)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.2, 0.3], help="of the Rayleigh time")
    ap.add_argument("--rested", action="store_true", help="continue and tilt the paper's rested pile")
    ap.add_argument("--seeds", type=int, default=0, help="paper repose runs per fraction (0: collisions only)")
    ap.add_argument("--no-rolling-friction", action="store_true", help="the repose runs without rolling friction")
    args = ap.parse_args()
    collisions(args.fractions)
    sphere_impacts(args.fractions)
    if args.rested:
        rested(args.fractions)
    if args.seeds:
        repose_seeds(args.fractions, args.seeds, not args.no_rolling_friction)
