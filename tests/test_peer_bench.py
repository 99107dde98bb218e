"""The peer benchmark (benches/peer/liggghts_bed.py), checked without LIGGGHTS or valgrind: the
decks that settle and restore each scene for the instruction counts, graindem's counted run on a
checkpoint, and the measure of a bed that compares the two codes' beds."""
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import graindem as gd

PEER = Path(__file__).resolve().parents[1] / "benches" / "peer"
BENCH, SCENE = PEER / "liggghts_bed.py", PEER / "peer_scene.py"


def load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench():
    return load(BENCH)


@pytest.fixture(scope="module")
def scene():
    return load(SCENE)


@pytest.mark.parametrize("scene, n", [("spheres", 1000), ("grains", 40)])
def test_count_decks_settle_then_restore_the_same_scene(bench, tmp_path, scene, n):
    bench.liggghts_count_decks(tmp_path, scene, n, 3000)
    settle, count = (tmp_path / "in.bed").read_text(), (tmp_path / "in.count").read_text()
    # the settled bed saved, then dumped for the comparison of the two beds
    assert settle.rstrip().endswith("run 3000\nwrite_restart settled.restart\n" + bench.LIGGGHTS_DUMP.rstrip())
    assert "read_restart settled.restart" in count and "read_data" not in count and "create_box" not in count
    # The restored scene keeps its particles: nothing is inserted or created again.
    assert not re.search(r"insert/pack|particletemplate|create_atoms|set group", count)
    assert ("fix ms all multisphere" in count) == (scene == "grains")
    assert ("fix integr all nve/sphere" in count) == (scene == "spheres")
    assert count.rstrip().endswith("run ${N}")
    # Same step, walls and contact law as the settling run.
    for key in ("timestep", "xplane", "yplane", "pair_style", "neighbor", "youngsModulus", "coefficientRollingFriction"):
        assert [line for line in settle.splitlines() if key in line] == [line for line in count.splitlines() if key in line], key


def test_graindem_count_runs_a_checkpoint_and_reports_its_contacts(bench, scene, tmp_path):
    sim, _ = scene.graindem_scene("spheres", 64, 1)
    sim.run(steps=6000)   # the lattice has collapsed onto itself: spheres in contact
    sim.save(tmp_path / "settled.ckpt")
    out = subprocess.run([sys.executable, "-c", bench.GRAINDEM_COUNT, str(tmp_path / "settled.ckpt"), "10", "64"],
                         capture_output=True, text=True, check=True)
    # The run from the checkpoint ends where the same run continued in process does.
    sim.run(steps=10)
    expected = 2 * sim.contact_statistics()[0] / 64
    assert expected > 0.5
    assert float(out.stdout.split()[-1]) == expected


def test_graindem_counts_cover_a_function_of_the_built_engine(bench):
    # callgrind's --toggle-collect names the step function: it must stay a function of its own
    # in the extension (not inlined), or the count is of nothing (the harness then stops).
    path, name = bench.GRAINDEM_STEP.rsplit("::", 1)
    legacy = "".join(f"{len(part)}{part}" for part in [*path.split("::"), name])   # _ZN...E mangling
    extension = Path(gd._core.__file__).read_bytes()
    assert legacy.encode() in extension, f"{bench.GRAINDEM_STEP} is not a symbol of {gd._core.__file__}"


def test_the_timed_deck_dumps_its_bed_after_the_windows(bench, tmp_path):
    bench.liggghts_deck(tmp_path, "spheres", 1000, 3000, 500, 2, turns=True)
    deck = (tmp_path / "in.bed").read_text()
    # after the windows' loop, to full precision (overlaps are micrometres at centimetre positions)
    assert deck.index("jump SELF window") < deck.index("write_dump all custom bed.dump id x y z radius")
    assert '"%d %.17g %.17g %.17g %.17g"' in deck


@pytest.mark.parametrize("kind, n, steps", [("spheres", 64, 6000), ("grains", 40, 100000)])
def test_the_bed_measure_finds_the_engines_own_contacts(bench, scene, kind, n, steps):
    """bed_contacts, given graindem's spheres, counts the contacts the engine has (on grains: not
    the overlaps of a grain's own spheres) with the same mean overlap."""
    sim, _ = scene.graindem_scene(kind, n, 1)
    sim.run(steps=steps)
    centres, radii = scene.sphere_centres(kind, sim)
    assert len(centres) == (n if kind == "spheres" else 5 * n)
    measured = bench.bed_contacts(centres, radii, float(sim.masses().sum() * 9.81))
    pairs, mean_overlap = sim.contact_statistics()
    assert pairs > 10
    assert measured["contacts_per_sphere"] == 2 * pairs / len(centres)
    # the same overlaps, summed in another order: a few units of the last place
    assert measured["mean_overlap"] == pytest.approx(mean_overlap, rel=1e-9)


def test_the_floor_load_of_a_sphere_at_rest_is_its_weight(bench, scene):
    """One sphere come to rest on the floor: the Hertz force of its overlap carries its weight
    (the dashpot has nothing left to add: its speed has decayed by ~e^-40)."""
    wheat = gd.Material("wheat", scene.RHO, scene.G, scene.NU)
    sim = gd.Simulation(gravity=(0, 0, -9.81))
    sim.set_interaction(wheat, wheat, restitution=scene.E_REST, friction=scene.MU)
    sim.add_plane((0, 0, 0), (0, 0, 1), wheat)
    sim.add_sphere((0, 0, scene.R), scene.R, wheat)
    sim.dt = scene.rayleigh_dt()
    sim.run(duration=0.05)
    measured = bench.bed_contacts(sim.positions(), np.full(1, scene.R), float(sim.masses()[0] * 9.81))
    assert measured["floor_load_over_weight"] == pytest.approx(1.0, abs=1e-6)


def test_a_bed_not_yet_formed_is_refused_by_name(bench, scene):
    """Spheres still apart after settling give no contacts to compare (the differences would
    divide by zero): the script says whose bed has not formed and which option settles longer."""
    apart = np.column_stack([np.arange(4) * 4 * scene.R, np.zeros(4), np.full(4, 3 * scene.R), np.full(4, scene.R)])
    touching = apart.copy()
    touching[:, 0] = np.arange(4) * 1.99 * scene.R
    g = {"weight": 1.0, "contacts_per_sphere": 1.5}
    with pytest.raises(SystemExit, match="LIGGGHTS' spheres touch none of each other.*--settle"):
        bench.measure_beds({}, dict(g), touching, apart)
    with pytest.raises(SystemExit, match="graindem's spheres touch none"):
        bench.measure_beds({}, dict(g), apart, touching)


def test_liggghts_waits_for_its_turns(bench, tmp_path):
    """Each window, and the dump, waits for its go file. LIGGGHTS' shell hands system() its words
    joined by spaces, quotes dropped: each wait, so passed to sh, must block until its file is
    there (an inline `bash -c "while ..."` became a syntax error that returned at once)."""
    bench.liggghts_deck(tmp_path, "spheres", 1000, 3000, 500, 2, turns=True)
    deck = (tmp_path / "in.bed").read_text().splitlines()
    waits = [line.split(None, 1)[1].replace('"', "") for line in deck if line.startswith("shell bash")]
    assert [w.split()[-1] for w in waits] == ["go_$k", "go_dump"]
    assert deck.index("shell bash wait_for.sh go_dump") == deck.index("jump SELF window") + 1
    for wait in waits:
        command = wait.replace("$k", "1")
        proc = subprocess.Popen(["sh", "-c", command], cwd=tmp_path)
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=0.5)    # still waiting
        (tmp_path / command.split()[-1]).touch()
        assert proc.wait(timeout=5) == 0


def test_the_timed_child_loads_only_what_running_the_bed_needs():
    # The child's peak memory is graindem's row of the table. The grain geometry it takes from
    # graindem.experiments reads units through graindem.lab, which once loaded every lab
    # reduction with it: pandas and SciPy, 100 MB charged to the engine. The harness's own
    # modules (subprocesses, threads, argument parsing) added ~3 MB while the child was the
    # harness script itself. Only what the child adds counts: an interpreter may load some of these
    # before any code of ours runs (a site .pth that patches certificates loads tempfile, shutil
    # and threading on some machines).
    probe = ("import runpy, sys; before = set(sys.modules); runpy.run_path(sys.argv[1], run_name='probe'); "
             "print(sorted({m.split('.')[0] for m in set(sys.modules) - before} & {'pandas', 'scipy', 'matplotlib', "
             "'statsmodels', 'subprocess', 'concurrent', 'argparse', 'tempfile', 'shutil', 'threading'}))")
    out = subprocess.run([sys.executable, "-c", probe, str(SCENE)], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_the_table_names_the_processor(bench, tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B13\nflags\t: fpu\n\n"
                    "processor\t: 1\nmodel name\t: AMD EPYC 7B13\n")
    assert bench.cpu_model(info) == "AMD EPYC 7B13"
    info.write_text("processor\t: 0\nflags\t: fpu\n")
    assert bench.cpu_model(info) == "unknown CPU"
    assert bench.cpu_model(tmp_path / "absent") == "unknown CPU"


@pytest.mark.parametrize("args, named", [(["--n", "0"], "--n"), (["--grains", "-5"], "--grains"),
                                         (["--repeat", "0"], "--repeat"), (["--settle", "ten"], "--settle")])
def test_bad_counts_are_refused_by_name(args, named):
    # Refused before LIGGGHTS is looked for or installed: the error names the option, the value
    # and the smallest allowed.
    out = subprocess.run([sys.executable, str(BENCH), *args], capture_output=True, text=True, check=False)
    assert out.returncode == 2, out.stderr
    assert f"argument {named}" in out.stderr and repr(args[1]) in out.stderr and "must be an integer >=" in out.stderr, out.stderr


def test_progress_goes_to_stderr_with_the_time_since_the_start(bench, capsys):
    # A long run (50 000 spheres: ~12 min) says each phase as it begins; the table on stdout
    # stays only the table.
    bench.progress("round 1 of 3: LIGGGHTS on one core, 2000 steps")
    out, err = capsys.readouterr()
    assert out == ""
    assert re.fullmatch(r"\[ +\d+ s\] round 1 of 3: LIGGGHTS on one core, 2000 steps\n", err), err


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="a round trip needs two cores")
def test_the_core_round_trip_is_measured(bench):
    # The example's two threads pass one cache line back and forth: some tens to hundreds of
    # nanoseconds on any multi-core machine. Under a nanosecond is no round trip at all; 100 us
    # would be the two threads taking turns on one core (each turn a time slice), not a latency.
    ns = bench.round_trip_probe()()
    assert 1.0 < ns < 1e5, ns


def test_without_cargo_there_is_no_round_trip(bench, monkeypatch, capsys):
    monkeypatch.setattr(bench.shutil, "which", lambda name: None)
    assert bench.round_trip_probe()() is None
    assert "core_round_trip did not build" in capsys.readouterr().err


def test_two_thread_rounds_are_told_apart_by_the_cores_placement(bench):
    # Three rounds with the cores close, one far apart: each round's ratio beside its round
    # trip, then the median of each group.
    one, two, trips = [0.34, 0.35, 0.34, 0.36], [0.18, 0.19, 0.20, 0.30], [70.0, 75.0, 68.0, 450.0]
    rounds, medians = bench.round_trip_lines(one, two, trips)
    assert rounds.endswith("1.89x (70 ns), 1.84x (75 ns), 1.70x (68 ns), 1.20x (450 ns)"), rounds
    assert medians.endswith("close 1.84x in 3 rounds; far apart 1.20x in 1 round"), medians
    assert bench.round_trip_lines(one[:1], two[:1], trips[:1])[1].endswith("far apart in no round")
