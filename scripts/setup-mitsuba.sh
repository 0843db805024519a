#!/usr/bin/env bash
# Installs Mitsuba 3 (PyPI, version $MITSUBA_VERSION) into .venv-mitsuba and the
# LLVM 19 shared library its llvm_ad_rgb variant JIT-compiles with (Debian 12's
# default libLLVM 15 aborts in that variant with "Cannot select: fminimum").
# Idempotent and quiet when everything is already there. Prints, as its last
# line, the environment the renders need (also written to .venv-mitsuba/env.sh,
# which scripts/mitsuba_render.py reads):
#   DRJIT_LIBLLVM_PATH=<libLLVM 19> DRJIT_CACHE_DIR=<temp folder>
# (Dr.Jit 1.4 was seen to ignore DRJIT_CACHE_DIR and keep its kernel cache in
# ~/.drjit; the driver reports JIT time separately either way.)
# Usage: bash scripts/setup-mitsuba.sh [--check]   (--check: only test, exit 1 if missing)
set -euo pipefail
cd "$(dirname "$0")/.."
MITSUBA_VERSION=${MITSUBA_VERSION:-3.9.0}
VENV=${HEMI_MITSUBA_VENV:-.venv-mitsuba}
SUDO=""; if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; fi

find_libllvm() {
  # The .so that the libllvm19 package ships (its path differs between releases).
  dpkg -L libllvm19 2>/dev/null | grep -E '/libLLVM[-.0-9a-z]*\.so(\.[0-9.]+)?$' | head -n1
}

installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }

check_only=0; [ "${1:-}" = "--check" ] && check_only=1

missing=()
for p in libllvm19 python3-venv; do installed "$p" || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  [ $check_only = 1 ] && { echo "setup-mitsuba: missing packages: ${missing[*]}" >&2; exit 1; }
  echo "setup-mitsuba: installing ${missing[*]} (Debian bookworm)" >&2
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq >/dev/null
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
LIBLLVM=$(find_libllvm)
[ -n "$LIBLLVM" ] && [ -f "$LIBLLVM" ] || { echo "setup-mitsuba: libLLVM 19 not found in package libllvm19" >&2; exit 1; }

have_mitsuba() {
  [ -x "$VENV/bin/python" ] && "$VENV/bin/python" - "$MITSUBA_VERSION" <<'PY' 2>/dev/null
import sys, importlib.metadata as m
import numpy  # the driver reads images back through numpy
sys.exit(0 if m.version("mitsuba") == sys.argv[1] else 1)
PY
}
if ! have_mitsuba; then
  [ $check_only = 1 ] && { echo "setup-mitsuba: no Mitsuba $MITSUBA_VERSION in $VENV" >&2; exit 1; }
  echo "setup-mitsuba: installing mitsuba==$MITSUBA_VERSION and numpy into $VENV" >&2
  [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip >/dev/null
  "$VENV/bin/python" -m pip install -q "mitsuba==$MITSUBA_VERSION" numpy >/dev/null
fi

CACHE=${DRJIT_CACHE_DIR:-${TMPDIR:-/tmp}/hemi-drjit-cache}
mkdir -p "$CACHE"
cat > "$VENV/env.sh" <<ENV
export DRJIT_LIBLLVM_PATH=$LIBLLVM
export DRJIT_CACHE_DIR=$CACHE
ENV
# A smoke test: the LLVM variant must load and render a one-pixel scene.
if [ $check_only = 0 ] && [ ! -f "$VENV/.smoke-ok" ]; then
  DRJIT_LIBLLVM_PATH=$LIBLLVM DRJIT_CACHE_DIR=$CACHE "$VENV/bin/python" - <<'PY'
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
s = mi.load_dict({"type": "scene", "e": {"type": "constant"}, "i": {"type": "path"},
                  "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 1, "height": 1}}})
v = float(mi.render(s, spp=4).numpy().mean())
assert abs(v - 1.0) < 1e-3, v
PY
  touch "$VENV/.smoke-ok"
fi
echo "DRJIT_LIBLLVM_PATH=$LIBLLVM DRJIT_CACHE_DIR=$CACHE"
