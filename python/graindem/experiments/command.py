"""`graindem run repose|compression|drop-weight|roller-mill CONFIG.toml [--seed N] [--out DIR] [--quick]`."""
from __future__ import annotations

import json
from pathlib import Path

__all__ = ["register"]

_SUMMARY = {
    "repose": ["angle_deg", "angles_deg", "angle_uncertainty_deg", "mass_upper_kg", "mass_lower_kg",
               "time_to_rest_s", "n_grains"],
    "compression": ["broken", "peak_force_N", "fracture_energy_mJ", "fracture_displacement_mm", "comparison"],
    "drop_weight": ["impacts_to_fracture", "breakage_probability", "impact_energy_J_per_kg", "absorbed_J_per_kg"],
    "roller_mill": ["grains_fed", "broken_fraction", "feed_d50_mm", "product_d50_mm", "fines_kg", "mean_force_fast_N",
                    "specific_energy_kWh_per_t", "emptied", "stopped_by", "mass_balance_kg"],
}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run a virtual test: repose, compression, drop-weight or roller-mill",
        description="Run a virtual experiment from a TOML config and write a run folder (run.json, result.json, "
                    "CSV, VTU/PVD, PNG). Ctrl-C leaves the folder marked incomplete.")
    p.add_argument("kind", choices=["repose", "compression", "drop-weight", "roller-mill"])
    p.add_argument("config", type=Path, help="TOML file, e.g. examples/zhoumai22/experiments/repose.toml")
    p.add_argument("--seed", type=int, default=0, help="any integer (default 0)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default: runs/KIND-seedN)")
    p.add_argument("--quick", action="store_true", help="a small fast run (see each experiment's quick scale)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from graindem.experiments import run_experiment
    from graindem.experiments.config import load_config

    kind = args.kind.replace("-", "_")
    config = load_config(args.config)
    if args.quick:
        config["quick"] = True
    out = args.out if args.out is not None else Path("runs") / f"{args.kind}-seed{args.seed}"
    try:
        result = run_experiment(kind, config, seed=args.seed, out_dir=out, progress=True)
    except KeyboardInterrupt:
        print(f"\ninterrupted: partial run folder {out} (run.json state 'incomplete')")
        return 130
    print(f"{args.kind} (seed {args.seed}):")
    for key in _SUMMARY[kind]:
        if key in result:
            print(f"  {key} = {json.dumps(result[key])}")
    print(f"written to {out}")
    return 0
