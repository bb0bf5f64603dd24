#!/usr/bin/env bash
# Set everything up, then run the C++ tests (ctest) and the Python tests (pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
echo "== C++ tests"
(cd build/cmake && ctest --output-on-failure)
echo "== ruff"
.venv/bin/ruff check openmm_sc tests benchmarks $(ls -d examples 2>/dev/null)
echo "== Python tests"
.venv/bin/python -m pytest "$@"
