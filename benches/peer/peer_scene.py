"""The peer benchmark's bed (liggghts_bed.py): the scene's physics, graindem's scene, and
graindem's timed run in turns with LIGGGHTS, which runs in a process of its own
(`python peer_scene.py SCENE N SETTLE STEPS REPEAT FOLDER`).

This module imports what that run needs and no more: the process's peak resident memory is
graindem's figure against LIGGGHTS', and the harness's own modules (subprocesses, threads,
argument parsing, temporary files: ~3 MB, measured) are no part of running the bed.
"""
from __future__ import annotations

import json
import math
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

import graindem as gd
from graindem.experiments.grains import rotation_matrix

R, RHO, G, NU = 2e-3, 1300.0, 6.484e7, 0.42
E_REST, MU, MU_R, SKIN = 0.405, 0.322, 0.039, 0.4e-3
SPACING = 2.2 * R


def lattice(n: int) -> tuple[np.ndarray, float]:
    side = max(2, round(n ** (1 / 3)))
    k = np.arange(n)
    layer, cell = divmod(k, side * side)
    iy, ix = divmod(cell, side)
    shift = 0.5 * SPACING * (layer % 2)
    pos = np.column_stack([(ix + 0.5) * SPACING + shift, (iy + 0.5) * SPACING + shift, (layer + 0.5) * SPACING])
    return pos, (side + 1) * SPACING


GRAIN = (6.35e-3, 3.50e-3, 2.83e-3, 5)   # length, width, thickness, spheres


def rayleigh_dt(radius: float = R, fraction: float = 0.2) -> float:
    return fraction * math.pi * radius * math.sqrt(RHO / G) / (0.1631 * NU + 0.8766)


def grain_clump():
    return gd.Clump.ellipsoid(*GRAIN)


def grain_dt() -> float:
    return rayleigh_dt(float(grain_clump().spheres[:, 3].min()), 0.1)


GRAIN_CELL = 1.1 * GRAIN[0]   # lattice cell of the grain fill, wider than a grain in any orientation


def grain_box(n: int) -> tuple[int, float, float, float]:
    """Cells per side, box side, fill height and box height for n grains on a lattice about
    4 layers deep."""
    side = max(2, math.ceil(math.sqrt(n / 4)))
    layers = math.ceil(n / side**2)
    return side, side * GRAIN_CELL, layers * GRAIN_CELL, (layers + 1) * GRAIN_CELL


def peak_rss_mb(pid: int) -> float:
    """The kernel's high-water mark of a process's resident memory (VmHWM), MB."""
    status = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(r"VmHWM:\s+(\d+)", status).group(1)) / 1024.0


# How often the waiting processes look for their go files (s). While one code times a window the
# others wait: on two cores each look costs the timed threads (a two-thread window of the grains
# ran 5-10 % slower beside looks every 20 ms).
POLL = 0.1


def graindem_scene(scene: str, n: int, threads: int):
    wheat = gd.Material("wheat", RHO, G, NU)
    sim = gd.Simulation(gravity=(0, 0, -9.81), seed=1)
    sim.set_interaction(wheat, wheat, restitution=E_REST, friction=MU, rolling_friction=MU_R, rolling_model="cdt")
    if scene == "spheres":
        pos, w = lattice(n)
        h = pos[:, 2].max() + 4 * R
        for p in pos:
            sim.add_sphere(p, R, wheat)
        sim.dt = rayleigh_dt()
    else:
        side, w, _, h = grain_box(n)   # the fill height bounds LIGGGHTS' insertion region
        clump, cell = grain_clump(), GRAIN_CELL
        rng = np.random.default_rng(1)
        for k in range(n):
            layer, rest = divmod(k, side * side)
            iy, ix = divmod(rest, side)
            q = rng.normal(size=4)
            sim.add_clump(clump, ((ix + 0.5) * cell, (iy + 0.5) * cell, (layer + 0.5) * cell), q / np.linalg.norm(q),
                          material=wheat)
        sim.dt = grain_dt()
    floor = sim.add_box((0, 0, 0), (w, w, h), wheat, open_faces=["+z"])
    sim.skin = SKIN
    sim.threads = threads
    return sim, floor


def run_graindem_child(scene: str, n: int, settle: int, steps: int, repeat: int, turns: str) -> None:
    """In a child process: build and settle one graindem run on one thread, say so (file
    `settled_g` in the folder `turns`), then for each go file `go_gK` run a window of `steps`
    steps on the threads the file names and say it is done (`done_gK`); print the results as
    JSON."""
    before = peak_rss_mb(os.getpid())   # Python, numpy and graindem, before any particle
    sim, floor = graindem_scene(scene, n, 1)
    sim.run(steps=settle)
    folder = Path(turns)
    (folder / "settled_g").touch()
    secs: dict[int, list[float]] = {}
    spheres = n if scene == "spheres" else n * GRAIN[3]
    for k in range(1, 2 * repeat + 1):
        go = folder / f"go_g{k}"
        while not go.exists():
            time.sleep(POLL)
        threads = int(go.read_text())
        sim.threads = threads
        t0 = time.perf_counter()
        sim.run(steps=steps)
        secs.setdefault(threads, []).append(time.perf_counter() - t0)
        if k == 1:
            one_thread_peak = peak_rss_mb(os.getpid())   # before any window on two threads
        if k == repeat:
            # The bed as old as LIGGGHTS' at its end (settle + repeat windows): compared with it.
            bed, bed_spheres = graindem_bed(scene, sim, floor)
            np.save(folder / "graindem_bed.npy", bed_spheres)
        (folder / f"done_g{k}").touch()
    print(json.dumps({"seconds": secs, "spheres": spheres, **bed, "rss_before_particles_mb": before, "rss_one_thread_mb": one_thread_peak}))


def graindem_bed(scene: str, sim, floor) -> tuple[dict, np.ndarray]:
    """graindem's own figures of its bed (its contacts, height, weight and the load on its box),
    and its spheres (centre, radius) for bed_contacts."""
    pairs, mean_overlap = sim.contact_statistics()
    centres, radii = sphere_centres(scene, sim)
    weight = float(sim.masses().sum() * 9.81)
    return ({"contacts_per_sphere": 2 * pairs / len(radii), "mean_overlap": mean_overlap,
             "bed_height": float(centres[:, 2].max()) + R, "weight": weight, "box_load_over_weight": floor.force[2] / -weight},
            np.column_stack([centres, radii]))


def sphere_centres(scene: str, sim) -> tuple[np.ndarray, np.ndarray]:
    """Every sphere's centre and radius. In the child, from only the arrays it needs (it saves
    them to a file: sending the positions to the parent as JSON lists grew the child by ~8 MB at
    10 000 spheres, which its peak RSS would have charged to the engine)."""
    positions = sim.positions()
    if scene == "spheres":
        return positions, np.full(len(positions), R)
    rotation = rotation_matrix(sim.orientations().T)   # 3 x 3 x grains: each grain's turns its clump's offsets
    spheres = grain_clump().spheres
    centres = positions[:, None, :] + np.einsum("ijn,kj->nki", rotation, spheres[:, :3])
    return centres.reshape(-1, 3), np.tile(spheres[:, 3], len(positions))


if __name__ == "__main__":
    scene, *nums, folder = sys.argv[1:]
    run_graindem_child(scene, *map(int, nums), folder)
