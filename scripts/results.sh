#!/usr/bin/env bash
# Regenerates everything under results/ (about 25 minutes on 2 cores). Run after `make setup`.
set -euo pipefail
cd "$(dirname "$0")/.."
C=.venv/bin/camarray
$C demo                                                   # results/demo/: run fan, 320x240, 52 cameras
$C calibrate out/calibration --quiet                      # results/calibration/: 52 cameras at 640x480
mkdir -p results/calibration
cp out/calibration/calibration_colour.png out/calibration/calibration_errors.png results/calibration/
.venv/bin/python -c "import json; c, e = (json.load(open(f'out/calibration/{n}.json')) for n in ('calibration', 'calibration_eval')); json.dump({'command': 'camarray calibrate out/calibration', **c['summary'], 'against_truth': e['summary']}, open('results/calibration/summary.json', 'w'), indent=1)"
for scene in fan balloon; do                              # results/<scene>/: the paper's setting at 320x240
  overlap=$([ "$scene" = fan ] && echo 4 || echo 0)         # the fan also under low light, k = 1 and 4
  $C run "$scene" --resolution 320x240 --out "out/run-$scene" --overlap "$overlap" --quiet
  mkdir -p "results/$scene"
  cp "out/run-$scene"/{scores.md,scores.json,comparison.png,comparison.mp4,scores_per_frame.png} "results/$scene/"
done
# results/fan-640x480/: the fan at the sensor's own resolution (about 10 more minutes)
$C run fan --resolution 640x480 --out out/run-fan-640 --overlap 4 --quiet
mkdir -p results/fan-640x480
cp out/run-fan-640/{scores.md,scores.json,comparison.png,comparison.mp4,scores_per_frame.png} results/fan-640x480/
