"""The graindem command line.

Subcommands register themselves: append (name, register) to SUBCOMMANDS, where
register(subparsers) adds a parser and sets `func` (called with the parsed args,
returning an exit status). `run` and `study` plug in the same way.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["SUBCOMMANDS", "register_subcommand", "build_parser", "main"]


def _register_calibrate(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="reduce lab data, fit the models and write a reproduction table",
        description="Run every calibration step a study folder's data allow (the folder holds calibrate.toml) "
                    "and write reproduction.csv/json, results.json, CSV tables and PNG figures.")
    p.add_argument("folder", type=Path, help="study folder, e.g. examples/zhoumai22")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: FOLDER/out)")
    p.set_defaults(func=_calibrate)


def _calibrate(args) -> int:
    from graindem.calibrate.study import run_study

    out = args.out if args.out is not None else args.folder / "out"
    table = run_study(args.folder, out)
    for section, part in table.groupby("section", sort=False):
        checked = part["reproduces"].dropna()
        print(f"{section}: {int(checked.sum())} of {len(checked)} figures reproduce, "
              f"{len(part) - len(checked)} cannot be checked")
        for _, r in part[part["reproduces"] == False].iterrows():  # noqa: E712
            print(f"  does not reproduce  {r['step']}: {r['quantity']}: published {r['published']:.6g}, "
                  f"graindem {r['graindem']:.6g}")
    print(f"written to {out}")
    return 0


def _register_run(subparsers) -> None:
    from graindem.experiments.command import register

    register(subparsers)


SUBCOMMANDS: list[tuple[str, callable]] = [("calibrate", _register_calibrate), ("run", _register_run)]


def register_subcommand(name: str, register) -> None:
    """Add a subcommand; register(subparsers) must add the parser and set func."""
    if any(n == name for n, _ in SUBCOMMANDS):
        raise ValueError(f"subcommand {name!r} is already registered")
    SUBCOMMANDS.append((name, register))


def _register_study(subparsers) -> None:
    from graindem.study import add_parser   # the whole workflow, study file to report

    add_parser(subparsers)


register_subcommand("study", _register_study)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="graindem", description="DEM engine and calibration toolkit for grains")
    sub = parser.add_subparsers(dest="command", required=True)
    for _, register in SUBCOMMANDS:
        register(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, KeyError, FileNotFoundError) as exc:
        # input errors already name the file, field, value and what is allowed
        print(f"graindem {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
