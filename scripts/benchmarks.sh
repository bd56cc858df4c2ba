#!/usr/bin/env bash
# Regenerates results/benchmarks/*.json (about 30 minutes on 2 cores, most of it `bench video`). Run after
# `make setup`, on an otherwise idle machine: the figures are timings.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p results/benchmarks
for what in render reconstruct sensor refocus mosaic interpolate video dataset loader; do
  .venv/bin/camarray bench "$what" --json > "results/benchmarks/$what.json.partial"
  mv "results/benchmarks/$what.json.partial" "results/benchmarks/$what.json"
done
