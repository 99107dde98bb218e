"""graindem against LIGGGHTS 3.8 on the same settled bed, side by side in one run.

The scene (issue 5): N monodisperse spheres, R = 2 mm, ρ = 1300 kg/m³, G = 6.484e7 Pa,
ν = 0.42, e = 0.405, μ = 0.322, constant-torque rolling friction μr = 0.039, Hertz with
tangential history, box walls of the same material, gravity, dt = 20 % of the Rayleigh time,
skin 0.4 mm. Both codes start from the same simple-cubic lattice (spacing 2.2 R, every other
layer shifted), settle for the same number of steps, and are then timed for the same number
of steps. The beds are compared (spheres in contact per sphere, bed height, bottom-wall load
against the weight) so the throughputs are for the same physics.

    python benches/peer/liggghts_bed.py --n 10000 --settle 20000 --steps 2000

LIGGGHTS is installed from Debian if absent (`apt-get install liggghts`).
"""
from __future__ import annotations

import argparse
import math
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import graindem as gd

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


def rayleigh_dt() -> float:
    return 0.2 * math.pi * R * math.sqrt(RHO / G) / (0.1631 * NU + 0.8766)


def ensure_liggghts() -> str:
    exe = shutil.which("liggghts")
    if exe is None:
        subprocess.run(["apt-get", "install", "-y", "-qq", "liggghts"], check=True)
        exe = shutil.which("liggghts")
    return exe


LIGGGHTS_INPUT = """atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
read_data {data}
neighbor {skin} bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype {young}
fix m2 all property/global poissonsRatio peratomtype {nu}
fix m3 all property/global coefficientRestitution peratomtypepair 1 {e}
fix m4 all property/global coefficientFriction peratomtypepair 1 {mu}
fix m5 all property/global coefficientRollingFriction peratomtypepair 1 {mur}
pair_style gran model hertz tangential history rolling_friction cdt
pair_coeff * *
timestep {dt}
fix gravi all gravity 9.81 vector 0.0 0.0 -1.0
fix xw1 all wall/gran model hertz tangential history rolling_friction cdt primitive type 1 xplane 0.0
fix xw2 all wall/gran model hertz tangential history rolling_friction cdt primitive type 1 xplane {w}
fix yw1 all wall/gran model hertz tangential history rolling_friction cdt primitive type 1 yplane 0.0
fix yw2 all wall/gran model hertz tangential history rolling_friction cdt primitive type 1 yplane {w}
fix zw1 all wall/gran model hertz tangential history rolling_friction cdt primitive type 1 zplane 0.0
set group all density {rho}
fix integr all nve/sphere
compute cn all contact/atom
compute cmean all reduce ave c_cn
compute zmax all reduce max z
thermo_style custom step atoms ke c_cmean c_zmax
thermo {thermo}
run {settle}
run {steps}
"""


def write_data(path: Path, pos: np.ndarray, w: float, h: float) -> None:
    lines = ["graindem lattice", "", f"{len(pos)} atoms", "1 atom types", "",
             f"0 {w} xlo xhi", f"0 {w} ylo yhi", f"0 {h} zlo zhi", "", "Atoms", ""]
    for k, p in enumerate(pos):
        lines.append(f"{k + 1} 1 {2 * R} {RHO} {p[0]:.9e} {p[1]:.9e} {p[2]:.9e}")
    path.write_text("\n".join(lines) + "\n")


def run_liggghts(exe: str, pos, w, h, settle, steps, ranks):
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        write_data(d / "bed.data", pos, w, h)
        young = 2 * G * (1 + NU)
        (d / "in.bed").write_text(LIGGGHTS_INPUT.format(
            w=w, h=h, skin=SKIN, young=young, nu=NU, e=E_REST, mu=MU, mur=MU_R, dt=rayleigh_dt(),
            data=d / "bed.data", rho=RHO, thermo=steps, settle=settle, steps=steps))
        cmd = [exe, "-in", "in.bed", "-log", "log.bed", "-echo", "none"]
        if ranks > 1:
            cmd = ["mpirun", "--allow-run-as-root", "-np", str(ranks)] + cmd
        t0 = time.perf_counter()
        out = subprocess.run(cmd, cwd=d, capture_output=True, text=True)
        if out.returncode != 0:
            raise RuntimeError(f"LIGGGHTS failed: {out.stderr[-2000:]} {out.stdout[-2000:]}")
        log = (d / "log.bed").read_text()
        rss = None
        loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", log)
        secs = float(loops[-1][0])
        thermo = re.findall(r"^\s*(\d+)\s+(\d+)\s+([0-9.eE+-]+)\s+([0-9.eE+-]+)\s+([0-9.eE+-]+)\s*$", log, re.M)
        last = thermo[-1]
        return {"seconds": secs, "contacts_per_sphere": float(last[3]), "bed_height": float(last[4]) + R,
                "wall_seconds": time.perf_counter() - t0, "rss": rss}


def run_graindem(pos, w, h, settle, steps, threads):
    wheat = gd.Material("wheat", RHO, G, NU)
    sim = gd.Simulation(gravity=(0, 0, -9.81), seed=1)
    sim.set_interaction(wheat, wheat, restitution=E_REST, friction=MU, rolling_friction=MU_R, rolling_model="cdt")
    for p in pos:
        sim.add_sphere(p, R, wheat)
    floor = sim.add_box((0, 0, 0), (w, w, h), wheat, open_faces=["+z"])
    sim.dt = rayleigh_dt()
    sim.skin = SKIN
    sim.threads = threads
    sim.run(steps=settle)
    t0 = time.perf_counter()
    sim.run(steps=steps)
    secs = time.perf_counter() - t0
    pairs, _ = sim.contact_statistics()
    weight = sim.masses().sum() * 9.81
    return {"seconds": secs, "contacts_per_sphere": 2 * pairs / len(pos),
            "bed_height": float(sim.positions()[:, 2].max()) + R, "bottom_load_over_weight": floor.force[2] / -weight}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[10000])
    ap.add_argument("--settle", type=int, default=20000, help="steps before timing (same for both codes)")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps")
    args = ap.parse_args()
    exe = ensure_liggghts()
    print(f"{'code':<22}{'N':>7}{'ranks/threads':>14}{'particle-steps/s':>18}{'contacts/sphere':>17}{'bed height mm':>15}")
    for n in args.n:
        pos, w = lattice(n)
        h = pos[:, 2].max() + 4 * R
        rows = []
        lig1 = run_liggghts(exe, pos, w, h, args.settle, args.steps, 1)
        rows.append(("LIGGGHTS 3.8", 1, lig1))
        if shutil.which("mpirun"):
            rows.append(("LIGGGHTS 3.8 (MPI)", 2, run_liggghts(exe, pos, w, h, args.settle, args.steps, 2)))
        g1 = run_graindem(pos, w, h, args.settle, args.steps, 1)
        g2 = run_graindem(pos, w, h, args.settle, args.steps, 2)
        rows += [("graindem", 1, g1), ("graindem", 2, g2)]
        for name, k, r in rows:
            rate = n * args.steps / r["seconds"]
            print(f"{name:<22}{n:>7}{k:>14}{rate:>18.3e}{r['contacts_per_sphere']:>17.2f}{1e3 * r['bed_height']:>15.2f}")
        ratio1 = lig1["seconds"] / g1["seconds"]
        print(f"graindem/LIGGGHTS (1 core): {ratio1:.2f}x; graindem 2 threads / 1 thread: {g1['seconds'] / g2['seconds']:.2f}x; "
              f"graindem bottom-wall load / weight: {g1['bottom_load_over_weight']:.3f}")


if __name__ == "__main__":
    main()
