"""Throughput of the engine on a settled bed of wheat-like spheres, 1 thread against 2.

A box holds N monodisperse spheres (R = 2 mm, rho = 1300 kg/m³, G = 6.484e7 Pa, nu = 0.42;
wheat-wheat and wheat-wall: e = 0.405, mu = 0.322, constant-torque rolling friction 0.039)
under gravity, with the default step (20 % of the Rayleigh time) and a 0.4 mm skin. The spheres
start on a lattice with a small random jitter and settle until the mean kinetic energy per
sphere is below `--ke-threshold` x m g R; only then is a fixed number of steps timed, once with
threads=1 and once with threads=2, both from the same settled state, and the two end states are
compared (the core is deterministic whatever the thread count).

The settled bed is checkpointed under benches/.cache/ (keyed by N, seed and graindem version),
so repeated runs skip settling; --resettle ignores the cache.

Run from the repository root, after `pip install -e .`:

    python benches/settle_bed.py                  # N = 10 000 and 50 000
    python benches/settle_bed.py --n 10000 --steps 2000
    python benches/settle_bed.py --quick          # small N, a smoke run of a few seconds
    python benches/settle_bed.py --repeat 3       # best of 3 alternating timings (noisy machines)

Throughput is particle-steps per second: N x timed steps / wall time of `sim.run`.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import graindem as gd

R = 2e-3
WHEAT = gd.Material("wheat", density=1300.0, shear_modulus=6.484e7, poisson=0.42)
SKIN = 0.4e-3
# Lattice spacing: a 10 % gap keeps the initial state overlap-free even with the jitter below.
SPACING = 2.2 * R
JITTER = 0.05 * R
CACHE = Path(__file__).resolve().parent / ".cache"


def build_bed(n: int, seed: int) -> gd.Simulation:
    """n spheres on a square-based lattice about as tall as it is wide, alternate layers shifted
    by half a spacing so the bed collapses into a random packing rather than a stack."""
    side = max(2, round(n ** (1.0 / 3.0)))
    width = (side + 0.5) * SPACING
    sim = gd.Simulation(gravity=(0.0, 0.0, -9.81), seed=seed)
    sim.set_interaction(WHEAT, WHEAT, restitution=0.405, friction=0.322, rolling_friction=0.039, rolling_model="cdt")
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    layer, cell = divmod(k, side * side)
    iy, ix = divmod(cell, side)
    shift = 0.5 * (layer % 2)
    centers = np.column_stack([(ix + 0.5 + shift) * SPACING, (iy + 0.5 + shift) * SPACING, (layer + 0.5) * SPACING])
    centers[:, :2] += rng.uniform(-JITTER, JITTER, size=(n, 2))
    for c in centers:
        sim.add_sphere(tuple(c), R, WHEAT)
    # The lid is far above the top layer: the bed is free to settle.
    sim.add_box((0.0, 0.0, 0.0), (width, width, 2.0 * centers[:, 2].max() + R), WHEAT)
    sim.skin = SKIN
    return sim


def settled_bed(n: int, seed: int, max_steps: int, ke_threshold: float, resettle: bool) -> tuple[gd.Simulation, str]:
    """A settled bed, from the cache if present; returns it and a note on where it came from."""
    path = CACHE / f"settled_n{n}_seed{seed}_v{gd.__version__}.ckpt"
    if path.exists() and not resettle:
        try:
            return gd.Simulation.load(path, materials=[WHEAT]), f"loaded {path.name}"
        except OSError as e:
            # A checkpoint written by an older build of the same version: settle afresh.
            print(f"  cache not readable ({e}); settling again", flush=True)
    sim = build_bed(n, seed)
    sim.threads = 0
    m = sim.masses()[0]
    ke_goal = ke_threshold * n * m * 9.81 * R
    chunk = 2000
    t0 = time.perf_counter()
    while sim.step < max_steps:
        sim.run(steps=min(chunk, max_steps - sim.step))
        ke = sim.kinetic_energy()
        print(f"  settling N={n}: step {sim.step}, t = {sim.time:.4f} s, KE/(N m g R) = {ke / (n * m * 9.81 * R):.2e}", flush=True)
        if ke < ke_goal:
            break
    else:
        raise SystemExit(f"N={n}: bed not settled after {max_steps} steps; raise --settle-steps")
    CACHE.mkdir(parents=True, exist_ok=True)
    sim.save(path)
    return sim, f"settled in {sim.step} steps ({time.perf_counter() - t0:.0f} s), saved {path.name}"


def timed(sim: gd.Simulation, threads: int, steps: int, warmup: int) -> tuple[float, np.ndarray]:
    """Particle-steps per second of `steps` steps with `threads`, and the end positions."""
    sim.threads = threads
    sim.run(steps=warmup)
    t0 = time.perf_counter()
    sim.run(steps=steps)
    wall = time.perf_counter() - t0
    return sim.count * steps / wall, sim.positions()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10_000, 50_000], help="numbers of spheres")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per thread count")
    ap.add_argument("--warmup", type=int, default=100, help="untimed steps before timing")
    ap.add_argument("--settle-steps", type=int, default=200_000, help="most steps allowed for settling")
    ap.add_argument("--ke-threshold", type=float, default=1e-3, help="settled when KE/N < this x m g R")
    ap.add_argument("--repeat", type=int, default=1, help="timings per thread count, alternating; the best is kept")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--resettle", action="store_true", help="ignore the cached settled bed")
    ap.add_argument("--quick", action="store_true", help="smoke run: N = 500, 200 steps")
    a = ap.parse_args(argv)
    if a.quick:
        a.n, a.steps, a.warmup = [500], 200, 20

    rows = []
    for n in a.n:
        base, note = settled_bed(n, a.seed, a.settle_steps, a.ke_threshold, a.resettle)
        print(f"N={n}: {note}", flush=True)
        ckpt = CACHE / f"timing_n{n}.ckpt"
        base.save(ckpt)
        pairs, mean_overlap = base.contact_statistics()
        rates, ends = {1: 0.0, 2: 0.0}, {}
        # Each timing starts from the same saved state, so all time the same work; alternating
        # the thread counts and keeping the best damps the noise of a shared machine.
        for _ in range(max(1, a.repeat)):
            for threads in (1, 2):
                rate, ends[threads] = timed(gd.Simulation.load(ckpt, materials=[WHEAT]), threads, a.steps, a.warmup)
                rates[threads] = max(rates[threads], rate)
        ckpt.unlink()
        same = bool(np.array_equal(ends[1], ends[2]))
        for threads in (1, 2):
            rows.append((n, threads, rates[threads], rates[2] / rates[1], 2.0 * pairs / n, mean_overlap, same))

    print()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the end")
    print(f"dt = {base.dt:.4e} s (0.2 x Rayleigh), skin = {SKIN * 1e3:.1f} mm, {a.steps} timed steps")
    print(f"{'N':>7} {'threads':>7} {'particle-steps/s':>17} {'2T/1T':>6} {'contacts/sphere':>15} {'mean overlap':>13} {'1T == 2T':>8}")
    for n, threads, rate, ratio, coord, ov, same in rows:
        print(f"{n:>7} {threads:>7} {rate:>17.4g} {ratio:>6.2f} {coord:>15.2f} {ov * 1e6:>10.3f} um {str(same):>8}")
    print("contacts/sphere = 2 x sphere-sphere pairs in contact / N (wall contacts excluded)")


if __name__ == "__main__":
    main()
