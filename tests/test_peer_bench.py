"""The peer benchmark's inputs for its instruction counts (benches/peer/liggghts_bed.py
--instructions), checked without LIGGGHTS or valgrind: the decks that settle and restore each
scene, and graindem's counted run on a checkpoint."""
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

import graindem as gd

BENCH = Path(__file__).resolve().parents[1] / "benches" / "peer" / "liggghts_bed.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("liggghts_bed", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("scene, n", [("spheres", 1000), ("grains", 40)])
def test_count_decks_settle_then_restore_the_same_scene(bench, tmp_path, scene, n):
    bench.liggghts_count_decks(tmp_path, scene, n, 3000)
    settle, count = (tmp_path / "in.bed").read_text(), (tmp_path / "in.count").read_text()
    assert settle.rstrip().endswith("run 3000\nwrite_restart settled.restart")
    assert "read_restart settled.restart" in count and "read_data" not in count and "create_box" not in count
    # The restored scene keeps its particles: nothing is inserted or created again.
    assert not re.search(r"insert/pack|particletemplate|create_atoms|set group", count)
    assert ("fix ms all multisphere" in count) == (scene == "grains")
    assert ("fix integr all nve/sphere" in count) == (scene == "spheres")
    assert count.rstrip().endswith("run ${N}")
    # Same step, walls and contact law as the settling run.
    for key in ("timestep", "xplane", "yplane", "pair_style", "neighbor", "youngsModulus", "coefficientRollingFriction"):
        assert [line for line in settle.splitlines() if key in line] == [line for line in count.splitlines() if key in line], key


def test_graindem_count_runs_a_checkpoint_and_reports_its_contacts(bench, tmp_path):
    sim, _ = bench.graindem_scene("spheres", 64, 1)
    sim.run(steps=6000)   # the lattice has collapsed onto itself: spheres in contact
    sim.save(tmp_path / "settled.ckpt")
    out = subprocess.run([sys.executable, "-c", bench.GRAINDEM_COUNT, str(tmp_path / "settled.ckpt"), "10", "64"],
                         capture_output=True, text=True, check=True)
    # The run from the checkpoint ends where the same run continued in process does.
    sim.run(steps=10)
    expected = 2 * sim.contact_statistics()[0] / 64
    assert expected > 0.5
    assert float(out.stdout.split()[-1]) == expected
