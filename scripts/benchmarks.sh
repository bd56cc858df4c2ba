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
# static-light reuse pays on long takes: the same render benchmark, 8 cameras, 30 frames each (1 s)
.venv/bin/camarray bench render --cameras 8 --frames 30 --json > results/benchmarks/render_long_take.json.partial
mv results/benchmarks/render_long_take.json.partial results/benchmarks/render_long_take.json
