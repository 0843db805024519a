#!/usr/bin/env bash
# Installs the Debian 12 packages hemi needs: Vulkan on lavapipe with ray query
# (Mesa >= 24.1 from bookworm-backports), the Vulkan loader, validation layers,
# and shaderc/glslang/SPIRV-Tools development files for the shader build.
# Idempotent and quiet when everything is already there.
set -euo pipefail

need_root() { if [ "$(id -u)" -ne 0 ]; then echo "sudo"; fi; }
SUDO=$(need_root)

PKGS=(libvulkan1 libvulkan-dev vulkan-tools vulkan-validationlayers
      libshaderc-dev glslang-dev spirv-tools pkg-config
      g++)  # libstdc++ for linking the static glslang/shaderc archives
MESA_MIN=24.1

mesa_ok() {
  local v
  v=$(dpkg-query -W -f='${Status} ${Version}' mesa-vulkan-drivers 2>/dev/null) || return 1
  case "$v" in "install ok installed "*) ;; *) return 1 ;; esac
  v=${v##* }; v=${v#*:}
  dpkg --compare-versions "$v" ge "$MESA_MIN"
}

missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ] && mesa_ok; then exit 0; fi

echo "setup: installing ${missing[*]:-} mesa-vulkan-drivers>=$MESA_MIN (bookworm-backports)" >&2

# Add bookworm-backports under the same Debian mirror the machine already uses.
if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
  uri=$(grep -hs '^URIs:' /etc/apt/sources.list.d/debian.sources 2>/dev/null | head -n1 | awk '{print $2}')
  if [ -z "$uri" ]; then
    uri=$(grep -hsE '^deb .*debian/? bookworm ' /etc/apt/sources.list 2>/dev/null | head -n1 | awk '{print $2}')
  fi
  uri=${uri:-http://deb.debian.org/debian}
  printf 'Types: deb\nURIs: %s\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' "$uri" \
    | $SUDO tee /etc/apt/sources.list.d/bookworm-backports.sources >/dev/null
fi

export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq >/dev/null
$SUDO apt-get install -y -qq --no-install-recommends "${PKGS[@]}" >/dev/null
$SUDO apt-get install -y -qq --no-install-recommends -t bookworm-backports mesa-vulkan-drivers >/dev/null
mesa_ok || { echo "setup: mesa-vulkan-drivers >= $MESA_MIN could not be installed" >&2; exit 1; }
