"""graindem against LIGGGHTS 3.8 on the same settled bed, side by side in one run.

The scene (issue 5): N monodisperse spheres, R = 2 mm, ρ = 1300 kg/m³, G = 6.484e7 Pa,
ν = 0.42, e = 0.405, μ = 0.322, constant-torque rolling friction μr = 0.039, Hertz with
tangential history, box walls of the same material, gravity, dt = 20 % of the Rayleigh time,
skin 0.4 mm. Both codes start from the same simple-cubic lattice (spacing 2.2 R, every other
layer shifted), settle for the same number of steps, and are then timed over the same windows
of steps (--repeat rounds, 3 by default). The machine is shared and its speed drifts, so
LIGGGHTS on one core and graindem stay alive side by side after settling (together, one core
each) and take their windows in turns: each round times LIGGGHTS, graindem on one thread and
graindem on two, one after the other, alone on the machine. Each code's best window is its
speed, the slowest is shown beside it, and the ratios are also given round by round (their
median). Just before each two-thread window the core-to-core round trip is measured (the example
core_round_trip, built with cargo): on a virtual machine the host moves the two cores about, and
the latency of a hand-off between them moves with them (75 to 640 ns within minutes on this
project's machine); a two-thread step, which hands its loops over and back, follows it, so the
two-thread ratio is printed round by round beside it. LIGGGHTS on two MPI ranks runs on its own afterwards (a waiting rank would spin). The
beds are compared, so that the throughputs are for the same physics: at the same age, each
code's spheres (LIGGGHTS' dump, graindem's positions) go through one function that gives the
spheres in contact per sphere, their mean overlap and the floor's load over the weight (the
Hertz force of each sphere's overlap with it), beside the bed height. On the sphere scene each
must agree within 5 %, else the script says which and exits with an error; the function is
first checked against graindem's own count of its contacts.

--grains N adds the multi-sphere scene: N wheat grains of 5 spheres (gd.Clump.ellipsoid of
6.35 x 3.50 x 2.83 mm, the same sphere positions and radii given to LIGGGHTS' fix
particletemplate/multisphere + fix multisphere), dropped into the same box from the same fill
region (graindem: a lattice at random orientations; LIGGGHTS: its insert/pack at random
positions), settled and timed for the same steps at 10 % of the smallest sphere's Rayleigh
time (graindem's default with clumps). The beds are statistically, not exactly, the same:
compare their heights.

Every run is a child process, so each reports its own peak resident memory (graindem's
includes Python with numpy and graindem before any particle, printed apart; MPI runs report none).
graindem's child runs peer_scene.py, which holds the scene and loads none of this harness's modules.

--instructions counts instead of timing: each code settles the scene at full speed and saves it
(LIGGGHTS' restart file, graindem's checkpoint); each is then restored under valgrind's callgrind
and run for --count-steps and for three times as many steps, on one core. The difference of the
two counts, over the sphere-steps between them, is the code's instructions a sphere-step: the
restore, the setup and the process's start cancel out. graindem's are counted in its steps alone
(callgrind's --toggle-collect on Simulation::one_step): counted over the whole Python process,
its idle threads and the interpreter moved the difference by up to a tenth on the grain bed
(555-588 a sphere-step in runs of one build, where the steps alone give 547.2 every time). Unlike a timing, the count does not move
with the machine's load, so its ratio is the one to read on a shared machine (the time ratio
follows it when both codes run their instructions about as fast; the timed windows say whether
they do). The settled beds are compared as in the timed runs (LIGGGHTS dumps its bed after its
restart file).

    python benches/peer/liggghts_bed.py --n 10000 --settle 20000 --steps 2000
    python benches/peer/liggghts_bed.py --n --grains 500 --grain-settle 100000   # grains only
    python benches/peer/liggghts_bed.py --n 10000 --grains 500 --instructions

LIGGGHTS (and for --instructions valgrind) is installed from Debian if absent (`apt-get
install liggghts valgrind`).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

# The bed lives beside this script (also when it is loaded by its path, as the tests do).
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from peer_scene import (E_REST, G, GRAIN, MU, MU_R, NU, POLL, R, RHO, SKIN, grain_box, grain_clump, grain_dt,
                        graindem_bed, graindem_scene, lattice, peak_rss_mb, rayleigh_dt)


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The processor's model name, or "unknown CPU": the table names it because the ratios
    move with it (the README's peer rows)."""
    try:
        found = re.search(r"^model name\s*:\s*(.+)$", cpuinfo.read_text(), re.MULTILINE)
    except OSError:
        found = None
    return found.group(1).strip() if found else "unknown CPU"


def scene_label(scene: str, n: int) -> str:
    return f"{n} spheres" if scene == "spheres" else f"{n} grains x {GRAIN[3]} spheres"


STARTED = time.monotonic()


def progress(what: str) -> None:
    """A line on stderr as each phase of a long run begins, with the seconds since the start
    (the table on stdout stays as it is)."""
    print(f"[{time.monotonic() - STARTED:7.0f} s] {what}", file=sys.stderr, flush=True)


# A round trip this long means the host has put the two cores far apart: on this project's
# machine the trips fell in two groups, 28-84 ns and 394-490 ns, with nothing between.
FAR_NS = 200.0


def round_trip_lines(one: list[float], two: list[float], trips: list[float]) -> list[str]:
    """The two-thread ratio round by round (one-thread and two-thread seconds of each round)
    beside the round trip measured before its two-thread window, and its median among the
    rounds whose cores were close and among those where they were far apart."""
    rounds = list(zip(one, two, trips))
    lines = ["graindem 2 threads / 1 thread round by round, with the core-to-core round trip just before the two-thread "
             "window: " + ", ".join(f"{a / b:.2f}x ({ns:.0f} ns)" for a, b, ns in rounds)]
    medians = []
    for label, far in (("close", False), ("far apart", True)):
        ratios = [a / b for a, b, ns in rounds if (ns >= FAR_NS) == far]
        medians.append(f"{label} {float(np.median(ratios)):.2f}x in {len(ratios)} round{'s' * (len(ratios) != 1)}" if ratios else f"{label} in no round")
    lines.append(f"  its median with the cores close (round trip under {FAR_NS:.0f} ns) and far apart: " + "; ".join(medians))
    return lines


def round_trip_probe():
    """A function giving the machine's core-to-core round trip now (ns, the example
    core_round_trip, built here once), or None without cargo or a second core: a two-thread step
    hands its loops over and back, and on a virtual machine that latency moves as the host
    places the cores."""
    root = HERE.parent.parent
    build = ["cargo", "build", "--release", "-q", "-p", "graindem-core", "--example", "core_round_trip"]
    if (os.cpu_count() or 1) < 2:
        return lambda: None
    if shutil.which("cargo") is None or subprocess.run(build, check=False, cwd=root).returncode != 0:
        print("no core-to-core round trips: the example core_round_trip did not build", file=sys.stderr)
        return lambda: None
    exe = root / "target" / "release" / "examples" / "core_round_trip"
    return lambda: float(subprocess.run([exe], capture_output=True, text=True, check=True).stdout)


def ensure_tool(name: str) -> str:
    """The path of a Debian-packaged program (liggghts, valgrind), installed if absent."""
    exe = shutil.which(name)
    if exe is None:
        subprocess.run(["apt-get", "install", "-y", "-qq", name], check=True)
        exe = shutil.which(name)
    return exe


LIGGGHTS_HEAD = """atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
{domain}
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
"""

LIGGGHTS_SPHERES = """set group all density {rho}
fix integr all nve/sphere
"""

# Grains: LIGGGHTS' own clump template and packing insertion (seeds must be distinct primes).
LIGGGHTS_GRAINS = """fix pts1 all particletemplate/multisphere 15485863 atom_type 1 density constant {rho} nspheres {nspheres} ntry 1000000 spheres {spheres} type 1
fix pdd1 all particledistribution/discrete 32452843 1 pts1 1.0
region fill block 0 {w} 0 {w} 0 {fill} units box
fix ins all insert/pack seed 32452867 distributiontemplate pdd1 insert_every once overlapcheck yes all_in yes vel constant 0 0 0 particles_in_region {n} region fill ntry_mc 10000
fix ms all multisphere
"""

LIGGGHTS_RUN = """compute cn all contact/atom
compute cmean all reduce ave c_cn
compute zmax all reduce max z
thermo_style custom step atoms ke c_cmean c_zmax
thermo {thermo}
run {settle}
{timed_runs}"""

# The bed after the timed windows, its spheres to full precision, for bed_contacts. In turns, once
# the peak memory has been read: the dump's buffers would count in it.
LIGGGHTS_DUMP = 'write_dump all custom bed.dump id x y z radius modify format "%d %.17g %.17g %.17g %.17g"\n'
LIGGGHTS_WAIT_DUMP = "shell bash wait_for.sh go_dump\n"

# Windows taken in turns with graindem: each waits for its go file (asleep), then says it is done.
# The wait is a script: LIGGGHTS' shell joins its words for system() and drops their quotes, so a
# loop written inline (bash -c "while ...") is a syntax error that returns at once.
WAIT_FOR = f'while [ ! -e "$1" ]; do sleep {POLL}; done\n'
LIGGGHTS_TURNS = """shell touch settled
variable k loop {repeat}
label window
shell bash wait_for.sh go_$k
run {steps}
shell touch done_$k
next k
jump SELF window
"""


def write_data(path: Path, pos: np.ndarray, w: float, h: float) -> None:
    lines = ["graindem lattice", "", f"{len(pos)} atoms", "1 atom types", "",
             f"0 {w} xlo xhi", f"0 {w} ylo yhi", f"0 {h} zlo zhi", "", "Atoms", ""]
    for k, p in enumerate(pos):
        lines.append(f"{k + 1} 1 {2 * R} {RHO} {p[0]:.9e} {p[1]:.9e} {p[2]:.9e}")
    path.write_text("\n".join(lines) + "\n")


def material_keys(scene: str, n: int) -> dict:
    """What every LIGGGHTS input of the scene fills in: the materials, the step and the box side."""
    w = lattice(n)[1] if scene == "spheres" else grain_box(n)[1]
    return dict(skin=SKIN, young=2 * G * (1 + NU), nu=NU, e=E_REST, mu=MU, mur=MU_R, rho=RHO, w=w,
                dt=rayleigh_dt() if scene == "spheres" else grain_dt())


def liggghts_deck(d: Path, scene: str, n: int, settle: int, steps: int, repeat: int, turns: bool) -> None:
    """Write LIGGGHTS' input for the sphere lattice (n spheres) or n grains into d: settle,
    then `repeat` timed windows of `steps` steps, in turns with graindem if `turns`."""
    timed = LIGGGHTS_TURNS.format(repeat=repeat, steps=steps) if turns else f"run {steps}\n" * repeat
    if turns:
        (d / "wait_for.sh").write_text(WAIT_FOR)
    timed += ((LIGGGHTS_WAIT_DUMP if turns else "") + LIGGGHTS_DUMP) if repeat else ""
    keys = dict(material_keys(scene, n), thermo=steps, settle=settle, timed_runs=timed, n=n)
    if scene == "spheres":
        pos, w = lattice(n)
        write_data(d / "bed.data", pos, w, pos[:, 2].max() + 4 * R)
        deck = LIGGGHTS_HEAD + LIGGGHTS_SPHERES + LIGGGHTS_RUN
        keys.update(domain=f"read_data {d / 'bed.data'}")
    else:
        _, w, fill, h = grain_box(n)
        spheres = " ".join(f"{v:.9e}" for row in grain_clump().spheres for v in row)
        deck = LIGGGHTS_HEAD + LIGGGHTS_GRAINS + LIGGGHTS_RUN
        keys.update(fill=fill, nspheres=GRAIN[3], spheres=spheres,
                    domain=f"region box block 0 {w} 0 {w} 0 {h} units box\ncreate_box 1 box")
    (d / "in.bed").write_text(deck.format(**keys))


# A settled scene restored from LIGGGHTS' restart file and run ${N} steps, for the counts.
LIGGGHTS_COUNT = """{motion}
compute cn all contact/atom
compute cmean all reduce ave c_cn
compute zmax all reduce max z
thermo_style custom step atoms ke c_cmean c_zmax
thermo ${{N}}
run ${{N}}
"""


def liggghts_count_decks(d: Path, scene: str, n: int, settle: int) -> None:
    """LIGGGHTS' inputs for --instructions in d: in.bed settles the scene and writes its
    restart file; in.count restores it and runs ${N} steps."""
    liggghts_deck(d, scene, n, settle, 0, 0, turns=False)
    with open(d / "in.bed", "a") as deck:
        deck.write("write_restart settled.restart\n" + LIGGGHTS_DUMP)
    motion = "fix integr all nve/sphere" if scene == "spheres" else "fix ms all multisphere"
    head = LIGGGHTS_HEAD.format(**material_keys(scene, n), domain="read_restart settled.restart")
    (d / "in.count").write_text(head + LIGGGHTS_COUNT.format(motion=motion))


def liggghts_command(exe: str, ranks: int) -> list[str]:
    cmd = [exe, "-in", "in.bed", "-log", "log.bed", "-echo", "none"]
    return ["mpirun", "--allow-run-as-root", "-np", str(ranks)] + cmd if ranks > 1 else cmd


def liggghts_result(d: Path, out: subprocess.CompletedProcess | None, rss: float | None, log: str = "log.bed") -> dict:
    """The timed windows and the bed at the end, from the log of a LIGGGHTS run in d (`out`:
    the run, checked)."""
    if out is not None and out.returncode != 0:
        raise RuntimeError(f"LIGGGHTS failed: {out.stderr[-2000:]} {out.stdout[-2000:]}")
    log = (d / log).read_text()
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", log)
    thermo = re.findall(r"^\s*(\d+)\s+(\d+)\s+([0-9.eE+-]+)\s+([0-9.eE+-]+)\s+([0-9.eE+-]+)\s*$", log, re.M)
    last = thermo[-1]
    return {"seconds": [float(loop[0]) for loop in loops[1:]], "spheres": int(loops[-1][3]), "contacts_per_sphere": float(last[3]),
            "bed_height": float(last[4]) + R, "rss_mb": rss}


def run_liggghts(exe: str, scene: str, n: int, settle: int, steps: int, ranks: int, repeat: int) -> dict:
    """One LIGGGHTS run on its own: settle, then `repeat` timed windows of `steps` steps."""
    progress(f"{scene_label(scene, n)}: LIGGGHTS on {ranks} MPI ranks on its own ({settle} steps to settle, then {repeat} windows)")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        liggghts_deck(d, scene, n, settle, steps, repeat, turns=False)
        child = Child(liggghts_command(exe, ranks), cwd=d)
        out = child.finish()
        return liggghts_result(d, out, child.peak if ranks == 1 else None)


class Child:
    """A child process writing to temporary files, its own peak resident memory polled until
    it exits (wait4's ru_maxrss would report the forking parent's size when that is larger:
    Linux carries it across fork and exec)."""

    def __init__(self, cmd: list[str], cwd=None):
        self.out, self.err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
        self.proc = subprocess.Popen(cmd, cwd=cwd, stdout=self.out, stderr=self.err, text=True)
        self.peak = 0.0

    def poll(self) -> None:
        if self.proc.poll() is None:
            try:
                self.peak = max(self.peak, peak_rss_mb(self.proc.pid))
            except (OSError, AttributeError):   # exited between poll() and the read
                pass
        elif self.proc.returncode != 0:
            self.err.seek(0)
            raise RuntimeError(f"{self.proc.args[0]} failed: {self.err.read()[-2000:]}")

    def finish(self) -> subprocess.CompletedProcess:
        while self.proc.poll() is None:
            self.poll()
            time.sleep(0.05)
        self.out.seek(0)
        self.err.seek(0)
        done = subprocess.CompletedProcess(self.proc.args, self.proc.returncode, self.out.read(), self.err.read())
        self.out.close()
        self.err.close()
        return done


def wait_for(path: Path, children: list[Child]) -> None:
    while not path.exists():
        for c in children:
            c.poll()
        time.sleep(POLL)


def run_in_turns(exe: str, scene: str, n: int, settle: int, steps: int, repeat: int, round_trip) -> tuple[dict, dict, dict]:
    """LIGGGHTS on one core and graindem settle side by side (one core each), then take their
    timed windows in turns, alone on the machine: per round LIGGGHTS, graindem on one thread,
    graindem on two (the order reversed every other round), the core-to-core round trip
    (`round_trip()`) measured just before each two-thread window. LIGGGHTS', graindem's
    one-thread and two-thread results."""
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        liggghts_deck(d, scene, n, settle, steps, repeat, turns=True)
        lig = Child(liggghts_command(exe, 1), cwd=d)
        gd_child = Child([sys.executable, str(HERE / "peer_scene.py"), scene, str(n), str(settle), str(steps), str(repeat), str(d)])
        progress(f"{scene_label(scene, n)}: LIGGGHTS and graindem settling side by side ({settle} steps, one core each)")
        for settled in ("settled", "settled_g"):
            wait_for(d / settled, [lig, gd_child])
        g_turn, trips = 0, []
        for k in range(1, repeat + 1):
            turns = ["lig", 1, 2] if k % 2 else [2, 1, "lig"]
            for who in turns:
                progress(f"round {k} of {repeat}: " + ("LIGGGHTS on one core" if who == "lig" else f"graindem on {who} thread{'s' * (who > 1)}")
                         + f", {steps} steps")
                if who == "lig":
                    (d / f"go_{k}").touch()
                    wait_for(d / f"done_{k}", [lig, gd_child])
                else:
                    if who == 2:
                        trips.append(round_trip())
                    g_turn += 1
                    # Written under another name and renamed: the child must not read it half written.
                    (d / "go_next").write_text(str(who))
                    (d / "go_next").rename(d / f"go_g{g_turn}")
                    wait_for(d / f"done_g{g_turn}", [lig, gd_child])
        lig.poll()
        lig_peak = lig.peak
        (d / "go_dump").touch()
        lig_out, g_out = lig.finish(), gd_child.finish()
        if g_out.returncode != 0:
            raise RuntimeError(f"graindem run failed: {g_out.stderr[-2000:]}")
        g = json.loads(g_out.stdout.strip().splitlines()[-1])
        lig1 = liggghts_result(d, lig_out, lig_peak)
        # Both beds at the same age, measured from their spheres by one function.
        measure_beds(lig1, g, np.load(d / "graindem_bed.npy"), np.loadtxt(d / "bed.dump", skiprows=9)[:, 1:])
        # Round 1 gives graindem's first window to one thread: its peak then is the one-thread run's.
        g1 = {**g, "seconds": g["seconds"]["1"], "rss_mb": g["rss_one_thread_mb"]}
        g2 = {**g, "seconds": g["seconds"]["2"], "rss_mb": gd_child.peak, "round_trip_ns": trips}
        return lig1, g1, g2


# Spheres of one grain overlap by much of their radius, contacts between grains by micrometres.
SAME_GRAIN = 0.2


def bed_contacts(centres: np.ndarray, radii: np.ndarray, weight: float) -> dict:
    """What a bed's spheres say of its contacts, the same way for both codes: spheres in contact
    per sphere, their mean overlap, and the load on the floor (z = 0) over the bed's weight,
    summed from each touching sphere's Hertz force 4/3 E* sqrt(R) d^1.5 (the bed is at rest, so
    the dashpot adds nothing; the side walls hold the rest of the weight by friction)."""
    from scipy.spatial import cKDTree

    i, j = cKDTree(centres).query_pairs(2 * radii.max(), output_type="ndarray").T
    overlap = radii[i] + radii[j] - np.linalg.norm(centres[i] - centres[j], axis=1)
    overlap = overlap[(overlap > 0) & (overlap < SAME_GRAIN * np.minimum(radii[i], radii[j]))]
    e_star = G * (1 + NU) / (1 - NU * NU)    # E / (2 (1 - nu^2)) for wheat on wheat, E = 2 G (1 + nu)
    into_floor = np.clip(radii - centres[:, 2], 0.0, None)
    floor = float(np.sum(4.0 / 3.0 * e_star * np.sqrt(radii) * into_floor**1.5))
    return {"contacts_per_sphere": 2 * len(overlap) / len(radii), "mean_overlap": float(overlap.mean()) if len(overlap) else 0.0,
            "floor_load_over_weight": floor / weight}


def measure_beds(lig: dict, g: dict, g_spheres: np.ndarray, lig_spheres: np.ndarray) -> None:
    """Both beds measured by bed_contacts from their spheres (rows: centre, radius), into their
    results' "bed". The weight is graindem's for both (LIGGGHTS' clumps take their mass from a
    Monte Carlo of the same spheres)."""
    g["bed"] = bed_contacts(g_spheres[:, :3], g_spheres[:, 3], g["weight"])
    lig["bed"] = bed_contacts(lig_spheres[:, :3], lig_spheres[:, 3], g["weight"])
    for code, r in (("LIGGGHTS'", lig), ("graindem's", g)):
        if r["bed"]["contacts_per_sphere"] == 0:
            sys.exit(f"{code} spheres touch none of each other after settling: the bed has not formed, "
                     "so there is nothing to compare; settle for more steps (--settle, --grain-settle)")
    check_measure(g, len(g_spheres))


def check_measure(g: dict, spheres: int) -> None:
    """bed_contacts on graindem's spheres must find the engine's own contacts: else it measures
    something else, and the comparison with LIGGGHTS' bed means nothing."""
    ours, engine = g["bed"], (g["contacts_per_sphere"], g["mean_overlap"])
    if abs(ours["contacts_per_sphere"] - engine[0]) * spheres > 2.5 or abs(ours["mean_overlap"] - engine[1]) > 1e-3 * engine[1]:
        raise RuntimeError(f"the bed measure disagrees with graindem's own contacts: {ours} against "
                           f"{engine[0]:.4f} contacts per sphere, mean overlap {engine[1]:.6e} m")


def table(scene: str, n: int, settle: int, steps: int, repeat: int, exe: str, round_trip) -> bool:
    """Runs the scene and prints its table; returns whether the beds are the same (always true
    for the grains, whose beds are only statistically the same)."""
    lig1, g1, g2 = run_in_turns(exe, scene, n, settle, steps, repeat, round_trip)
    rows = [("LIGGGHTS 3.8", 1, lig1)]
    if shutil.which("mpirun"):
        rows.append(("LIGGGHTS 3.8 (MPI)", 2, run_liggghts(exe, scene, n, settle, steps, 2, repeat)))
    rows += [("graindem", 1, g1), ("graindem", 2, g2)]
    label = scene_label(scene, n)
    print(f"\n{label}: {settle} steps to settle, then {repeat} rounds of timed windows of {steps} steps "
          f"(LIGGGHTS on one core and graindem in turns); the best window and the slowest")
    print(f"{'code':<22}{'ranks/threads':>14}{'sphere-steps/s':>16}{'slowest':>11}{'contacts/sphere':>17}{'bed height mm':>15}{'peak RSS MB':>13}")
    for name, k, r in rows:
        best, slowest = (r["spheres"] * steps / f(r["seconds"]) for f in (min, max))
        rss = "-" if r["rss_mb"] is None else f"{r['rss_mb']:.0f}"
        print(f"{name:<22}{k:>14}{best:>16.3e}{slowest:>11.2e}{r['contacts_per_sphere']:>17.2f}{1e3 * r['bed_height']:>15.2f}{rss:>13}")
    t_lig1, t_g1, t_g2 = (min(r["seconds"]) for r in (lig1, g1, g2))
    # Round by round: the windows of one round are seconds apart, so they share the machine's state.
    per_round = [sorted(a / b for a, b in zip(lig1["seconds"], g1["seconds"])), sorted(a / b for a, b in zip(g1["seconds"], g2["seconds"]))]
    median = [float(np.median(r)) for r in per_round]
    print(f"graindem/LIGGGHTS (1 core): {t_lig1 / t_g1:.2f}x best windows, {median[0]:.2f}x median of the rounds "
          f"({', '.join(f'{x:.2f}' for x in per_round[0])}); graindem 2 threads / 1 thread: {t_g1 / t_g2:.2f}x best, "
          f"{median[1]:.2f}x median ({', '.join(f'{x:.2f}' for x in per_round[1])})")
    if None not in g2["round_trip_ns"]:
        print("\n".join(round_trip_lines(g1["seconds"], g2["seconds"], g2["round_trip_ns"])))
    print(f"peak RSS graindem/LIGGGHTS: {g1['rss_mb'] / lig1['rss_mb']:.2f} (graindem's on one thread, before its first window on "
          f"two; the process's whole peak, after both, is the two-thread row's); "
          f"graindem's process before any particle: {g1['rss_before_particles_mb']:.0f} MB")
    return same_bed(scene, lig1, g1)


# How far the two beds may differ and still count as the same (the sphere scene: both codes start
# from one lattice, so their beds differ only as two integrators of the same laws do).
SAME_BED = 0.05


def same_bed(scene: str, lig: dict, g: dict) -> bool:
    """Prints the two beds' contacts per sphere, mean overlap, floor load and height (measured
    from their spheres alike, see bed_contacts) and their differences; for the sphere scene,
    whether each is within SAME_BED."""
    rows = [("spheres in contact per sphere", "contacts_per_sphere", 1.0, ".3f"), ("mean overlap um", "mean_overlap", 1e6, ".4f"),
            ("floor load / weight", "floor_load_over_weight", 1.0, ".4f")]
    pairs = [(name, lig["bed"][key] * unit, g["bed"][key] * unit, fmt) for name, key, unit, fmt in rows]
    pairs.append(("bed height mm", 1e3 * lig["bed_height"], 1e3 * g["bed_height"], ".2f"))
    checked = scene == "spheres"
    same = True
    print(f"the beds at the same age, from their spheres (LIGGGHTS, graindem, difference"
          f"{f'; the same within {100 * SAME_BED:.0f} %' if checked else '; the grain beds are filled differently: not checked'}):")
    for name, a, b, fmt in pairs:
        diff = b / a - 1
        ok = abs(diff) <= SAME_BED
        same &= ok or not checked
        print(f"  {name:<30}{a:>12{fmt}}{b:>12{fmt}}{100 * diff:>+9.2f} %{('  same' if ok else '  DIFFERENT') if checked else ''}")
    print(f"  graindem's box (floor and sides) carries {g['box_load_over_weight']:.4f} of the weight")
    return same


# A settled graindem scene restored from its checkpoint and run on one thread, for the counts:
# prints its contacts per sphere.
GRAINDEM_COUNT = """import sys
import graindem as gd
sim = gd.Simulation.load(sys.argv[1])
sim.threads = 1
sim.run(steps=int(sys.argv[2]))
print(2 * sim.contact_statistics()[0] / int(sys.argv[3]))
"""


# The function whose calls graindem's counts cover: one step of the engine, on the thread that runs it.
GRAINDEM_STEP = "graindem_core::simulation::Simulation::one_step"


def callgrind_count(cmd: list[str], cwd: Path, within: str | None = None) -> tuple[int, str]:
    """Instructions a command executes under callgrind (its whole process, or only inside the
    calls of the function `within`), and its stdout."""
    toggle = [f"--toggle-collect={within}"] if within else []
    out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", *toggle, *cmd], cwd=cwd,
                         capture_output=True, text=True)
    found = re.search(r"Collected : (\d+)", out.stderr)
    if out.returncode != 0 or found is None:
        raise RuntimeError(f"{cmd[0]} under callgrind failed: {out.stderr[-2000:]} {out.stdout[-2000:]}")
    if within and int(found.group(1)) == 0:
        raise RuntimeError(f"{cmd[0]} under callgrind: no instructions inside {within} (inlined, or renamed?)")
    return int(found.group(1)), out.stdout


def instruction_table(exe: str, scene: str, n: int, settle: int, steps: int) -> bool:
    """--instructions: both codes settle the scene at full speed (side by side, one core each)
    and save it; each is restored under callgrind and run `steps` and 3 × `steps` steps (two at a
    time). Prints each code's instructions a sphere-step between the two and their ratio, and
    the settled beds side by side; returns whether they are the same (see same_bed)."""
    spheres = n if scene == "spheres" else n * GRAIN[3]
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        liggghts_count_decks(d, scene, n, settle)
        progress(f"{scene_label(scene, n)}: LIGGGHTS and graindem settling side by side at full speed ({settle} steps)")
        lig = Child(liggghts_command(exe, 1), cwd=d)
        sim, floor = graindem_scene(scene, n, 1)
        sim.run(steps=settle)
        sim.save(d / "settled.ckpt")
        g, g_spheres = graindem_bed(scene, sim, floor)
        del sim, floor
        lig_bed = liggghts_result(d, lig.finish(), None)   # raises if LIGGGHTS failed
        measure_beds(lig_bed, g, g_spheres, np.loadtxt(d / "bed.dump", skiprows=9)[:, 1:])
        runs = {("LIGGGHTS 3.8", k): [exe, "-in", "in.count", "-var", "N", str(k), "-log", f"log.count{k}", "-echo", "none"]
                for k in (steps, 3 * steps)}
        runs.update({("graindem", k): [sys.executable, "-c", GRAINDEM_COUNT, str(d / "settled.ckpt"), str(k), str(spheres)]
                     for k in (steps, 3 * steps)})
        progress(f"counting under callgrind, two runs at a time: {steps} and {3 * steps} steps of each code")
        with ThreadPoolExecutor(max_workers=2) as pool:
            counted = dict(zip(runs, pool.map(lambda run: callgrind_count(runs[run], d, GRAINDEM_STEP if run[0] == "graindem" else None), runs)))
        contacts = {"LIGGGHTS 3.8": liggghts_result(d, None, None, f"log.count{3 * steps}")["contacts_per_sphere"],
                    "graindem": float(counted[("graindem", 3 * steps)][1].split()[-1])}
    per = {code: (counted[(code, 3 * steps)][0] - counted[(code, steps)][0]) / (2 * steps * spheres) for code in contacts}
    label = scene_label(scene, n)
    print(f"\n{label}: {settle} steps to settle, then instructions counted by callgrind on one core from step "
          f"{steps} to {3 * steps} after the restore")
    print(f"{'code':<22}{'instructions/sphere-step':>26}{'contacts/sphere':>17}")
    for code in per:
        print(f"{code:<22}{per[code]:>26.1f}{contacts[code]:>17.2f}")
    ratio = per["LIGGGHTS 3.8"] / per["graindem"]
    print(f"LIGGGHTS/graindem instructions: {ratio:.2f}x (3x would be {per['LIGGGHTS 3.8'] / 3:.0f} a sphere-step for graindem)")
    return same_bed(scene, lig_bed, g)


def at_least(low: int):
    """An argparse type: an integer no smaller than `low` (a bed of no spheres, or no window
    to time, has no throughput to compare)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low:
            raise argparse.ArgumentTypeError(f"{text!r} must be an integer >= {low}")
        return value
    return parse


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    counts, steps = at_least(1), at_least(0)
    ap.add_argument("--n", type=counts, nargs="*", default=[10000], help="sphere counts of the sphere scene")
    ap.add_argument("--settle", type=steps, default=20000, help="steps before timing (same for both codes)")
    ap.add_argument("--steps", type=counts, default=2000, help="timed steps per window")
    ap.add_argument("--repeat", type=counts, default=3, help="rounds of timed windows after settling; each code's best is kept")
    ap.add_argument("--grains", type=counts, nargs="*", default=[], help="grain counts of the multi-sphere scene")
    ap.add_argument("--instructions", action="store_true",
                    help="count instructions a sphere-step with callgrind instead of timing (see above)")
    ap.add_argument("--count-steps", type=counts, default=50, help="--instructions: counted from this many steps to three times as many")
    ap.add_argument("--grain-settle", type=steps, default=100000,
                    help="steps before timing the grains (500 grains are at rest after 100 000; 2 000 are still falling after 30 000)")
    args = ap.parse_args()
    exe = ensure_tool("liggghts")
    print(f"{os.cpu_count()} CPUs ({cpu_model()}); load average {os.getloadavg()[0]:.2f} at the start")
    scenes = [("spheres", n, args.settle) for n in args.n] + [("grains", n, args.grain_settle) for n in args.grains]
    if args.instructions:
        ensure_tool("valgrind")
        same = [instruction_table(exe, scene, n, settle, args.count_steps) for scene, n, settle in scenes]
    else:
        round_trip = round_trip_probe()
        same = [table(scene, n, settle, args.steps, args.repeat, exe, round_trip) for scene, n, settle in scenes]
        print(f"load average {os.getloadavg()[0]:.2f} at the end")
    if not all(same):
        sys.exit("the two codes' beds differ (see above): their figures are not for the same physics")


if __name__ == "__main__":
    main()
