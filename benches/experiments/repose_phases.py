"""Benchmark (not a test): the paper's angle-of-repose run, phase by phase, in instructions.

A repose run's time is not one figure: the grains fall, settle, wait on the baffle as it is
pulled, flow, and then creep to rest, and each phase has its own cost a step and its own share
of the steps. This runs the paper's run (Table 7 parameters, 50 g of wheat) once at full speed,
saving a checkpoint at the start of each phase and counting its steps; each checkpoint is then
restored under valgrind's callgrind on one thread (installed from Debian if absent) and run for
`--count-steps` and four times as many steps. The difference is the phase's instructions a step,
a figure the machine's load does not move; weighted by the phases' steps it gives the run's.

    python benches/experiments/repose_phases.py [--seed 0] [--count-steps 100] [--keep DIR]
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from graindem.experiments import repose, run_experiment

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "examples/zhoumai22/experiments/repose.toml"
# The repose test's calls of run_until, in order.
PHASES = ["fall", "settle", "baffle pulled", "flow", "flow to rest"]
COUNT = """
import sys
import graindem as gd
sim = gd.Simulation.load(sys.argv[1])
sim.threads = 1
sim.run(steps=int(sys.argv[2]))
"""


def peer_module():
    """The peer benchmark, for its callgrind counter and its Debian installer."""
    spec = importlib.util.spec_from_file_location("liggghts_bed", ROOT / "benches/peer/liggghts_bed.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_saving_phases(folder: Path, seed: int) -> tuple[list[Path], list[int], dict, float]:
    """The paper's run, with a checkpoint at the start of each phase and each phase's steps."""
    checkpoints, steps = [], []
    plain = repose.run_until

    def saving(sim, *args, **kwargs):
        path = folder / f"phase{len(checkpoints)}.ckpt"
        sim.save(path)
        checkpoints.append(path)
        start = sim.step
        try:
            return plain(sim, *args, **kwargs)
        finally:
            steps.append(sim.step - start)

    repose.run_until = saving
    try:
        start = time.perf_counter()
        result = run_experiment("repose", CONFIG, seed=seed, out_dir=folder / "run", progress=False)
        wall = time.perf_counter() - start
    finally:
        repose.run_until = plain
    if len(checkpoints) != len(PHASES):
        raise RuntimeError(f"the repose test ran {len(checkpoints)} phases; this script names {len(PHASES)}: {PHASES}")
    return checkpoints, steps, result, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--count-steps", type=int, default=100, help="steps of the shorter counted run (the longer: 4x)")
    ap.add_argument("--keep", type=Path, help="folder to keep the phases' checkpoints in (default: a temporary one)")
    args = ap.parse_args()
    if args.count_steps < 1:
        sys.exit(f"--count-steps = {args.count_steps} must be >= 1")
    peer = peer_module()
    peer.ensure_tool("valgrind")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        checkpoints, steps, result, wall = run_saving_phases(folder, args.seed)
        print(f"seed {args.seed}: {result['angle_deg']:.2f} deg in {sum(steps)} steps, {wall:.1f} s at full speed")
        short, long = args.count_steps, 4 * args.count_steps
        runs = [(k, n) for k in range(len(PHASES)) for n in (short, long)]
        with ThreadPoolExecutor(max_workers=2) as pool:
            counts = list(pool.map(lambda kn: peer.callgrind_count(
                [sys.executable, "-c", COUNT, str(checkpoints[kn[0]]), str(kn[1])], folder)[0], runs))
    per_step = [(counts[2 * k + 1] - counts[2 * k]) / (long - short) for k in range(len(PHASES))]
    print(f"\n{'phase':<16}{'steps':>9}{'share':>8}{'instructions/step':>20}{'share of the run':>18}")
    total = sum(s * i for s, i in zip(steps, per_step))
    for name, s, i in zip(PHASES, steps, per_step):
        print(f"{name:<16}{s:>9}{s / sum(steps):>8.1%}{i:>20,.0f}{s * i / total:>18.1%}")
    print(f"{'run':<16}{sum(steps):>9}{'':>8}{total / sum(steps):>20,.0f}   ({total / 1e9:.1f} G instructions)")


if __name__ == "__main__":
    main()
