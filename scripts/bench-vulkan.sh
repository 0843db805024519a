#!/usr/bin/env bash
# CPU vs Vulkan (software BVH, ray query) side by side, for BENCHMARKS.md.
# Each configuration runs ROUNDS times, interleaved with the others, so the
# machine's drift hits all of them alike; the table shows every run.
# Usage: bash scripts/bench-vulkan.sh [ROUNDS]   (builds the release binary first)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-2}
cargo build --release --quiet --bin hemi
HEMI=./target/release/hemi
TOYCAR=../shared/assets/gltf-samples/ToyCar/glTF/ToyCar.gltf
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
row() { # label, json
  python3 - "$1" "$2" <<'PY'
import json, sys
label, path = sys.argv[1], sys.argv[2]
j = json.load(open(path))
g = j.get("gpu") or {}
s = g.get("seconds", {})
acc = g.get("accel", "-")
build = s.get("bvh_upload", j["seconds"]["bvh_build"])
print(f"| {label} | {j['backend']} | {acc} | {j['width']}x{j['height']} | {j['spp']} | {j['seconds']['render']:.2f} | "
      f"{j['samples_per_second']/1e6:.3f} | {j['rays']['per_second']/1e6:.2f} | "
      f"{s.get('shader_compile', 0):.2f} / {s.get('pipeline', 0):.2f} | {s.get('upload', 0)*1e3:.1f} / {build*1e3:.1f} | "
      f"{s.get('dispatch', 0):.2f} / {s.get('readback', 0)*1e3:.0f} ms | {j['image_mean']:.5f} |")
PY
}
echo "machine: $(nproc) threads, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); device: $($HEMI info | head -1)"
echo
echo "| scene | backend | accel | size | spp | render s | M samples/s | M rays/s | compile / pipeline s | upload / BVH-or-AS ms | dispatch s / readback | image mean |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
run() { # label, json name, args...
  local label=$1 name=$2; shift 2
  $HEMI render "$@" --json -o "$tmp/$name.pfm" 2>/dev/null > "$tmp/$name.json"
  row "$label" "$tmp/$name.json"
}
for r in $(seq "$rounds"); do
  for b in "cpu" "vulkan --accel bvh" "vulkan --accel rayquery"; do
    # shellcheck disable=SC2086
    run "cornell" c --backend $b builtin:cornell --width 512 --height 512 --spp 16
  done
done
for r in $(seq "$rounds"); do
  for b in "cpu" "vulkan --accel bvh" "vulkan --accel rayquery"; do
    # shellcheck disable=SC2086
    run "ToyCar, sky 1,1,1" t --backend $b "$TOYCAR" --sky 1,1,1 --width 512 --height 512 --spp 4
  done
done
