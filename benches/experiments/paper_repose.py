"""Benchmark (not a test): the paper's full angle-of-repose run, 50 g of wheat, Table 7 parameters.

python benches/experiments/paper_repose.py [OUT_DIR]   -> wall time, throughput and the result
"""
import argparse
import json
import time
from pathlib import Path

from graindem.experiments import run_experiment

CONFIG = Path(__file__).resolve().parents[2] / "examples/zhoumai22/experiments/repose.toml"

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out_dir", nargs="?", type=Path, default=Path("runs/bench-repose"), help="output folder")
    out = ap.parse_args().out_dir
    start = time.perf_counter()
    r = run_experiment("repose", CONFIG, seed=0, out_dir=out, progress=True)
    wall = time.perf_counter() - start
    steps = r["simulated_time_s"] / r["time_step_s"]
    spheres = r["n_grains"] * 5
    print(json.dumps({k: r[k] for k in ("angle_deg", "angles_deg", "angle_uncertainty_deg", "mass_upper_kg",
                                          "mass_lower_kg", "time_to_rest_s", "n_grains", "simulated_time_s")}))
    print(f"wall {wall:.1f} s, {steps:.0f} steps, {spheres * steps / wall / 1e6:.2f} M sphere-steps/s")
