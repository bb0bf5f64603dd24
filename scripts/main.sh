#!/usr/bin/env bash
# The main job: set everything up, make a small jammed packing (300 rods,
# alpha = 3, phi = 0.66) with FIRE on this CPU, and measure it end to end.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
OUT="${OUT:-results/main.h5}"
mkdir -p "$(dirname "$OUT")"
echo "== pack"
.venv/bin/openmm-sc pack --n 300 --alpha 3 --phi 0.66 --seed 1 --out "$OUT" --name main
if .venv/bin/openmm-sc --help | grep -q analyze; then
    echo "== analyze"
    .venv/bin/openmm-sc analyze "$OUT"
fi
if .venv/bin/openmm-sc --help | grep -q moduli; then
    echo "== moduli"
    .venv/bin/openmm-sc moduli "$OUT" --bulk --shear
fi
echo "== wrote $OUT"
