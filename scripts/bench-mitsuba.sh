#!/usr/bin/env bash
# hemi against Mitsuba 3 (llvm_ad_rgb) for BENCHMARKS.md: `hemi bench --peer
# mitsuba` on the built-in Cornell box at 256x256 and on ToyCar (108,936
# triangles, lit by a white sky), hemi's default estimator (auto: NEE on the
# Cornell box, naive on ToyCar, chosen by the pilot of src/pilot.rs; power light
# pick), every backend (the CPU; Vulkan with the software BVH and with ray
# query, on lavapipe here). Each scene runs twice, pairing like with like:
# plain Monte Carlo (hemi --sampler independent, Mitsuba's independent) and
# stratified (hemi's default sobol, Mitsuba's ldsampler). Each run interleaves
# hemi's configurations and Mitsuba render by render, so all see the same
# machine load. Outputs: out/bench-{cornell,toycar}-{independent,stratified}/.
# Usage: bash scripts/bench-mitsuba.sh [cpu|cpu,vulkan] [ESTIMATORS]   (default
# cpu,vulkan and auto; e.g. `auto,mis` adds MIS beside the pilot's choice;
# installs Mitsuba first if missing)
set -euo pipefail
cd "$(dirname "$0")/.."
BACKENDS=${1:-cpu,vulkan}
ESTIMATORS=${2:-auto}
bash scripts/setup-mitsuba.sh >/dev/null
cargo build --release --quiet --bin hemi
HEMI=./target/release/hemi
TOYCAR=../shared/assets/gltf-samples/ToyCar/glTF/ToyCar.gltf
COMMON=(--width 256 --height 256 --estimator "$ESTIMATORS" --light-pick power --backend "$BACKENDS"
        --accel bvh,rayquery --seeds 2 --spp-max 64 --peer mitsuba)
set -x
for pair in "independent independent" "sobol ldsampler"; do
  set -- $pair
  name=$([ "$1" = sobol ] && echo stratified || echo independent)
  $HEMI bench builtin:cornell "${COMMON[@]}" --sampler "$1" --mitsuba-sampler "$2" \
    --reference-spp 1024 --out "out/bench-cornell-$name"
  $HEMI bench "$TOYCAR" --sky 1,1,1 "${COMMON[@]}" --sampler "$1" --mitsuba-sampler "$2" \
    --reference-spp 1024 --out "out/bench-toycar-$name"
done
