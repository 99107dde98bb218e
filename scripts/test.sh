#!/usr/bin/env bash
# Installs graindem (building the Rust core) with its test dependencies, then runs every test:
# the engine's Rust tests and the Python suite.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -e ".[test]"
cargo test --workspace --quiet
python3 -m pytest -q "$@"
