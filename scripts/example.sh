#!/usr/bin/env bash
# Installs graindem and runs its main job on the bundled example: the calibration study of the
# paper's wheat (examples/zhoumai22) in quick mode — lab reduction, the Box–Behnken campaign of
# virtual angle-of-repose runs, response surface and ANOVA, solve and verification, Tavares
# fits, compression validation — ending in runs/zhoumai22/report.html. A few minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -e .
out="${1:-runs/zhoumai22}"
graindem study examples/zhoumai22/study.toml --quick --out "$out"
