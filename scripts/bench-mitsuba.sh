#!/usr/bin/env bash
# hemi against Mitsuba 3 (llvm_ad_rgb) for BENCHMARKS.md: `hemi bench --peer
# mitsuba` on the built-in Cornell box at 256x256 and on ToyCar (108,936
# triangles, lit by a white sky), hemi's default estimator (NEE, power light
# pick). Each run interleaves hemi and Mitsuba renders, so both see the same
# machine load. Outputs: out/bench-cornell/ and out/bench-toycar/.
# Usage: bash scripts/bench-mitsuba.sh   (installs Mitsuba first if missing)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-mitsuba.sh >/dev/null
cargo build --release --quiet --bin hemi
HEMI=./target/release/hemi
TOYCAR=../shared/assets/gltf-samples/ToyCar/glTF/ToyCar.gltf
set -x
$HEMI bench builtin:cornell --width 256 --height 256 --estimator nee --light-pick power \
  --spp-max 128 --seeds 3 --reference-spp 2048 --peer mitsuba --out out/bench-cornell
$HEMI bench "$TOYCAR" --sky 1,1,1 --width 256 --height 256 --estimator nee --light-pick power \
  --spp-max 64 --seeds 2 --reference-spp 1024 --peer mitsuba --out out/bench-toycar
