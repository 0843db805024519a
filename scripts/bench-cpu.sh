#!/usr/bin/env bash
# CPU throughput figures for BENCHMARKS.md, measured in one run on this machine.
# Usage: bash scripts/bench-cpu.sh   (builds the release binary first)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet --bin hemi --example bvh_bench
HEMI=./target/release/hemi
TOYCAR=../shared/assets/gltf-samples/ToyCar/glTF/ToyCar.gltf
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cores=$(nproc)
row() { # name, json file
  python3 - "$1" "$2" "$cores" <<'PY'
import json, sys
name, path, cores = sys.argv[1], sys.argv[2], int(sys.argv[3])
j = json.load(open(path))
r = j["rays"]
print(f"| {name} | {j['width']}x{j['height']} | {j['spp']} | {j['triangles']} | {j['seconds']['render']:.2f} | "
      f"{r['per_second']/1e6:.2f} | {r['per_second']/1e6/j['threads']:.2f} | {j['samples_per_second']/1e6:.3f} | "
      f"{j['seconds']['bvh_build']*1e3:.1f} ({j['seconds']['bvh_build']/j['triangles']*1e9:.0f} ms/Mtri) | {j['bvh']['sah_cost']:.1f} |")
PY
}
echo "threads: $cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs))"
echo
echo "| scene | size | spp | triangles | render s | M rays/s | M rays/s/core | M samples/s | BVH build ms | SAH |"
echo "|---|---|---|---|---|---|---|---|---|---|"
$HEMI render builtin:cornell --width 512 --height 512 --spp 64 --json -o "$tmp/c.pfm" > "$tmp/c.json"
row "builtin:cornell" "$tmp/c.json"
if [ -f "$TOYCAR" ]; then
  $HEMI render "$TOYCAR" --sky 1,1,1 --width 512 --height 512 --spp 16 --json -o "$tmp/t.pfm" 2>/dev/null > "$tmp/t.json"
  row "ToyCar (sky 1,1,1)" "$tmp/t.json"
fi
echo
echo "BVH build on 1M triangles (examples/bvh_bench.rs):"
./target/release/examples/bvh_bench 1000000 100000 | grep -E "build"
