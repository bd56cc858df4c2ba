#!/usr/bin/env bash
# Regenerates everything under results/ (about 150 minutes on 2 cores). Run after `make setup`.
set -euo pipefail
cd "$(dirname "$0")/.."
C=.venv/bin/camarray
$C demo                                                   # results/demo/: run fan, 320x240, 52 cameras
$C report results/demo --out results/report/demo.html --screenshot results/report/demo_report.png  # its page
$C calibrate out/calibration --new --quiet                     # results/calibration/: 52 cameras at 640x480
mkdir -p results/calibration
cp out/calibration/calibration_colour.png out/calibration/calibration_errors.png results/calibration/
.venv/bin/python -c "import json; c, e = (json.load(open(f'out/calibration/{n}.json')) for n in ('calibration', 'calibration_eval')); json.dump({'command': 'camarray calibrate out/calibration', **c['summary'], 'against_truth': e['summary']}, open('results/calibration/summary.json', 'w'), indent=1)"
for scene in fan balloon; do                              # results/<scene>/: the paper's setting at 320x240
  overlap=$([ "$scene" = fan ] && echo 4 || echo 0)         # the fan also under low light, k = 1 and 4
  # --bitrate 4000000: these results were made at the paper's 4 Mb/s, before the default rate scaled with the
  # pixels (1 Mb/s at 320x240, issue 25); leave it out to regenerate them at the new default
  $C run "$scene" --resolution 320x240 --out "out/run-$scene" --overlap "$overlap" --bitrate 4000000 --quiet
  mkdir -p "results/$scene"
  cp "out/run-$scene"/{scores.md,scores.json,comparison.png,comparison.mp4,scores_per_frame.png} "results/$scene/"
  if [ "$scene" = balloon ]; then cp out/run-balloon/burst.png results/balloon/; fi  # the burst, close up
done
# results/fan-640x480/: the fan at the sensor's own resolution (about 10 more minutes)
$C run fan --resolution 640x480 --out out/run-fan-640 --overlap 4 --quiet
mkdir -p results/fan-640x480
cp out/run-fan-640/{scores.md,scores.json,comparison.png,comparison.mp4,scores_per_frame.png} results/fan-640x480/
# results/calibration-wide/: plane + parallax on the 96-camera SIG05 wide rig at 640x480 (about 6 minutes)
rm -rf out/calibration-wide
$C render checkerboard --rig sig05-wide --resolution 640x480 --duration 0.001 --spp 1 --quiet --out out/calibration-wide
$C calibrate out/calibration-wide --quiet
mkdir -p results/calibration-wide
.venv/bin/python -c "import json; c, e = (json.load(open(f'out/calibration-wide/{n}.json')) for n in ('calibration', 'calibration_eval')); s = c['summary']; s['plane_parallax'].pop('plane_from_reference_px'); json.dump({'command': 'camarray calibrate out/calibration-wide (rig sig05-wide, 640x480)', **s, 'against_truth': e['summary']}, open('results/calibration-wide/summary.json', 'w'), indent=1)"
# results/refocus/: a focal stack of the fan scene through the wide rig (synthetic aperture, SIG05 §6; 2 minutes)
rm -rf out/refocus-fan
$C render fan --rig sig05-wide --trigger synchronous --resolution 320x240 --duration 0.0333 --quiet --out out/refocus-fan
$C calibrate out/refocus-fan --quiet
$C capture out/refocus-fan --registers out/refocus-fan/calibration.json --stream raw --quiet
$C refocus out/refocus-fan --stack 2.0,5.0,7 --out out/refocus-fan/stack
mkdir -p results/refocus
cp out/refocus-fan/stack/*.png out/refocus-fan/stack/*.json out/refocus-fan/stack/focal_stack.mp4 results/refocus/  # pictures, records, video, contact sheet
$C view out/refocus-fan --screenshot results/refocus/view.png   # the live page, in headless chromium
# the wall's stripes in the stack, measured against the depths where the camera step's parallax is a whole
# number of brick courses (the sparse aperture's aliasing; every camera, and every other row and column)
.venv/bin/python -m camarray.apps.aperture.aliasing out/refocus-fan results/refocus
# results/foliage/: seeing through foliage, single camera | plain | matted synthetic aperture (SIG05 §6.1; 12 minutes)
$C sap foliage --out out/sap-foliage --quiet
mkdir -p results/foliage
cp out/sap-foliage/{foliage.png,scores.md,scores.json,focal_stack.mp4} results/foliage/

# results/hybrid/: hybrid aperture, a fast fan in a dim room through sig05-tight (SIG05 §6.2; 4 minutes)
$C hybrid --out out/hybrid --quiet
mkdir -p results/hybrid
cp out/hybrid/{hybrid.png,scores.md,scores.json} results/hybrid/

# results/mosaic/: HDR mosaics of the vista through sig05-mosaic, metered three ways, lenses measured on a chart (SIG05 §4.1; 8 minutes), and
# the designed size of the 10 %-overlap mosaic (the float EXRs stay in out/mosaic: 100 MB each)
$C mosaic --out out/mosaic --quiet
$C mosaic --plan --rig sig05-mosaic-10 --out out/mosaic-plan-10 --quiet
mkdir -p results/mosaic
cp out/mosaic/{mosaic.png,errors.png,insets.png,peers.png,scores.md,scores.json} results/mosaic/
cp out/mosaic-plan-10/plan.json results/mosaic/plan-10.json
# results/mosaic/video/: the HDR video mosaic, 8 frames of the vista with a car driving through, registered once
# (the stills' calibration renders reused; about 30 minutes: each metering's 8 frames rendered at its exposures)
$C mosaic --video 8 --out out/mosaic --quiet
mkdir -p results/mosaic/video
cp out/mosaic/video/{video.mp4,per_frame.png,scores.md,scores.json} results/mosaic/video/
# results/mosaic-55/: the same cameras at 55 % overlap (sig05-mosaic-55, ours): the margin that closes the seams
# the cameras' placement errors open at 50 % (about 14 minutes: renders of its own)
$C mosaic --rig sig05-mosaic-55 --out out/mosaic-55 --no-peers --quiet
mkdir -p results/mosaic-55
cp out/mosaic-55/{mosaic.png,insets.png,scores.md,scores.json} results/mosaic-55/

# results/view-interpolation/: virtual views at any (x, y, t) of the wide rig, flow | blend | the dissolves
# against the truth, for the ball and the spinning top, with the sampling plots (SIG05 §5; 20 minutes)
for scene in ball top; do
  $C interpolate "$scene" --out "out/interpolate-$scene" --quiet
  mkdir -p "results/view-interpolation/$scene"
  cp "out/interpolate-$scene"/{comparison.png,time_dilation.mp4,bullet_time.mp4,scores.md,scores.json} \
    "results/view-interpolation/$scene/"
done
# the sampling plots of those runs (SIG05 eq. 1 with interpolate's subject 0.8 m before the plane; seconds)
.venv/bin/camarray sampling --near-m 0.8 --plot out/sampling-interpolate > /dev/null
mkdir -p results/view-interpolation/sampling
cp out/sampling-interpolate/{sampling-xt.png,sampling-xy.png,sampling.json} results/view-interpolation/sampling/
# results/dataset/: the example dataset (8 samples, ≈ 3.5 min), its index, what the loader reads, its report
$C dataset docs/examples/dataset.toml --workers 2 --out out/datasets/dataset --quiet
mkdir -p results/dataset && cp out/datasets/dataset/dataset.json results/dataset/dataset.json
.venv/bin/python -m camarray.dataset.loader out/datasets/dataset > results/dataset/loader.txt
$C report out/datasets/dataset --screenshot results/dataset/report.png
# results/dataset-stages/: every [pipeline] stage on the samples it can run on (3 samples, ≈ 1.5 min): each
# sample's sample.json (its stages and scores), its focal stack, and the report's screenshot
$C dataset docs/examples/dataset-stages.toml --workers 2 --out out/datasets/stages --overwrite --quiet
mkdir -p results/dataset-stages && cp out/datasets/stages/scores.md results/dataset-stages/
for s in out/datasets/stages/samples/s*; do
  cp "$s/sample.json" "results/dataset-stages/$(basename "$s").json"
  if [ -f "$s/refocus/focal_stack.png" ]; then
    cp "$s/refocus/focal_stack.png" "results/dataset-stages/$(basename "$s")-focal_stack.png"
  fi
done
$C report out/datasets/stages --screenshot results/dataset-stages/report.png --window 1280x4400
# results/depth/: the reference view's depth through a 5x5 grid, the plane-sweep baseline scored with the HCI
# benchmark's metrics, for the fan and the foliage (beyond the papers; about 3 minutes each)
for scene in fan foliage; do
  rm -rf "out/depth-$scene"
  $C render "$scene" --rig grid --grid 5x5 --trigger synchronous --resolution 320x240 --duration 0.0333 --quiet \
    --out "out/depth-$scene"
  $C calibrate "out/depth-$scene" --quiet
  $C capture "out/depth-$scene" --registers "out/depth-$scene/calibration.json" --stream raw --quiet
  $C depth "out/depth-$scene" --out "out/depth-$scene/depth" --quiet
  mkdir -p "results/depth/$scene"
  cp "out/depth-$scene/depth"/{scores.md,scores.json,depth.png} "results/depth/$scene/"
done
