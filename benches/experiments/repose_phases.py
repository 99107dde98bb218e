"""Benchmark (not a test): the paper's angle-of-repose run, phase by phase, in instructions.

A repose run's time is not one figure: the grains fall, settle, wait on the baffle as it is
pulled, flow, and then creep to rest, and each phase has its own cost a step and its own share
of the steps. This runs the paper's run (Table 7 parameters, 50 g of wheat) once at full speed,
saving a checkpoint at the start of each phase and every `--sample-every` steps within it, and
counting its steps; each checkpoint is then restored under valgrind's callgrind on one thread
(installed from Debian if absent) and run for `--count-steps` and four times as many steps. The
difference is the instructions a step from there, a figure the machine's load does not move;
each stands for the steps to the next checkpoint, which weight it into the phase's and the run's.
(A long phase changes as it goes: the flow to rest's last grains roll alone.)

    python benches/experiments/repose_phases.py [--seed 0] [--count-steps 100] [--sample-every 25000] [--keep DIR]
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


def run_saving_phases(folder: Path, seed: int, every: int) -> tuple[list[list[tuple[Path, int]]], list[int], dict, float]:
    """The paper's run, with each phase's checkpoints (path, steps into the phase: one at its
    start, then one at the first check `every` steps or more after the last) and its steps."""
    samples, steps = [], []
    plain = repose.run_until

    def saving(sim, *args, **kwargs):
        phase, start = len(samples), sim.step
        taken = []
        samples.append(taken)

        def save():
            path = folder / f"phase{phase}_{len(taken)}.ckpt"
            sim.save(path)
            taken.append((path, sim.step - start))

        def sample(s_):
            if s_.step - start - taken[-1][1] >= every:
                save()
            if given is not None:
                given(s_)

        given = kwargs.pop("sample", None)
        save()
        try:
            return plain(sim, *args, sample=sample, **kwargs)
        finally:
            steps.append(sim.step - start)

    repose.run_until = saving
    try:
        start = time.perf_counter()
        result = run_experiment("repose", CONFIG, seed=seed, out_dir=folder / "run", progress=False)
        wall = time.perf_counter() - start
    finally:
        repose.run_until = plain
    if len(samples) != len(PHASES):
        raise RuntimeError(f"the repose test ran {len(samples)} phases; this script names {len(PHASES)}: {PHASES}")
    return samples, steps, result, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--count-steps", type=int, default=100, help="steps of the shorter counted run (the longer: 4x)")
    ap.add_argument("--sample-every", type=int, default=25000, help="steps between a phase's counted checkpoints")
    ap.add_argument("--keep", type=Path, help="folder to keep the phases' checkpoints in (default: a temporary one)")
    args = ap.parse_args()
    for name in ("count_steps", "sample_every"):
        if getattr(args, name) < 1:
            sys.exit(f"--{name.replace('_', '-')} = {getattr(args, name)} must be >= 1")
    peer = peer_module()
    peer.ensure_tool("valgrind")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        samples, steps, result, wall = run_saving_phases(folder, args.seed, args.sample_every)
        print(f"seed {args.seed}: {result['angle_deg']:.2f} deg in {sum(steps)} steps, {wall:.1f} s at full speed")
        short, long = args.count_steps, 4 * args.count_steps
        points = [path for taken in samples for path, _ in taken]
        runs = [(path, n) for path in points for n in (short, long)]
        with ThreadPoolExecutor(max_workers=2) as pool:
            counts = list(pool.map(lambda pn: peer.callgrind_count(
                [sys.executable, "-c", COUNT, str(pn[0]), str(pn[1])], folder)[0], runs))
    at = {path: (counts[2 * k + 1] - counts[2 * k]) / (long - short) for k, path in enumerate(points)}
    # each checkpoint's count for the steps from it to the next (or to the phase's end)
    phase_total = [sum(at[path] * ((taken[j + 1][1] if j + 1 < len(taken) else n) - into) for j, (path, into) in enumerate(taken))
                   for taken, n in zip(samples, steps)]
    print(f"\n{'phase':<16}{'steps':>9}{'share':>8}{'instructions/step':>20}{'share of the run':>18}   counted at (steps in: instructions/step)")
    total = sum(phase_total)
    for name, s, t, taken in zip(PHASES, steps, phase_total, samples):
        where = ", ".join(f"{into}: {at[path] / 1e6:.3f} M" for path, into in taken)
        print(f"{name:<16}{s:>9}{s / sum(steps):>8.1%}{t / max(s, 1):>20,.0f}{t / total:>18.1%}   {where}")
    print(f"{'run':<16}{sum(steps):>9}{'':>8}{total / sum(steps):>20,.0f}   ({total / 1e9:.1f} G instructions)")


if __name__ == "__main__":
    main()
