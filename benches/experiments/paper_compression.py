"""Benchmark (not a test): the paper's full compression run, 10.2 s of loading at 15 mm/min.

python benches/experiments/paper_compression.py [OUT_DIR]   -> wall time and the result
"""
import json
import sys
import time
from pathlib import Path

from graindem.experiments import run_experiment

CONFIG = Path(__file__).resolve().parents[2] / "examples/zhoumai22/experiments/compression.toml"

if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/bench-compression")
    start = time.perf_counter()
    r = run_experiment("compression", CONFIG, seed=0, out_dir=out, progress=True)
    wall = time.perf_counter() - start
    r.pop("curve")
    print(json.dumps(r, indent=1))
    print(f"wall {wall:.1f} s")
