#!/usr/bin/env bash
# Installs graindem and runs its main job on the bundled example: the paper's wheat
# (examples/zhoumai22), every calibration step its data allow, with a reproduction table.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -e .
out="${1:-runs/zhoumai22}"
graindem calibrate examples/zhoumai22 --out "$out"
