#!/usr/bin/env bash
# Installs the system packages lightdepth builds against (Embree 3, libclang for bindgen),
# if they are missing. Debian/Ubuntu: apt-get as root, or through sudo. Elsewhere: says what
# to install and exits non-zero.
set -euo pipefail

pkgs=(libembree-dev libclang-dev)

have_headers() {
  # libclang itself (libclang.so / libclang-NN.so.*), not libclang-cpp, which images often ship.
  [ -f /usr/include/embree3/rtcore.h ] &&
    ls /usr/lib/llvm-*/lib/libclang.so* /usr/lib/*/libclang-[0-9]*.so* /usr/lib/*/libclang.so* >/dev/null 2>&1
}

if ! command -v cargo >/dev/null 2>&1; then
  echo "error: cargo not found. Install Rust (https://rustup.rs) and re-run." >&2
  exit 1
fi

if command -v apt-get >/dev/null 2>&1 && command -v dpkg >/dev/null 2>&1; then
  missing=()
  for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  if [ ${#missing[@]} -gt 0 ]; then
    echo "Installing missing system packages: ${missing[*]}"
    if [ "$(id -u)" -eq 0 ]; then sudo=(); elif command -v sudo >/dev/null 2>&1; then sudo=(sudo); else
      echo "error: need root or sudo to install: ${missing[*]}" >&2; exit 1; fi
    export DEBIAN_FRONTEND=noninteractive
    "${sudo[@]}" apt-get update -qq
    "${sudo[@]}" apt-get install -y -qq "${missing[@]}"
  fi
  exit 0
fi

if have_headers; then
  exit 0
fi

cat >&2 <<'MSG'
error: lightdepth needs Embree 3 (headers <embree3/rtcore.h> and libembree3) and libclang.
  Debian/Ubuntu: apt-get install libembree-dev libclang-dev
  Fedora:        dnf install embree-devel clang-devel
  Arch:          pacman -S embree clang   (Embree 3 headers must be available)
  macOS:         brew install embree@3 llvm, then set LIBCLANG_PATH
MSG
exit 1
