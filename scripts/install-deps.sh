#!/usr/bin/env bash
# Installs the system packages lightdepth builds against (Embree 3 or 4, libclang for bindgen),
# if they are missing, and checks that cargo is new enough for the crate's rust-version.
# Debian/Ubuntu: apt-get as root, or through sudo (`libembree-dev` is Embree 3 on Debian 12 and
# Embree 4 on Debian 13 and Ubuntu 24.04; either works). Elsewhere: says what to install and exits
# non-zero when it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

pkgs=(libembree-dev libclang-dev)

have_embree() {
  local d
  for d in "${EMBREE_INCLUDE_DIR:-/nonexistent}" /usr/include /usr/local/include /opt/homebrew/include; do
    [ -f "$d/embree4/rtcore.h" ] || [ -f "$d/embree3/rtcore.h" ] && return 0
  done
  return 1
}

have_libclang() {
  # libclang itself (libclang.so / libclang-NN.so.*), not libclang-cpp, which images often ship.
  ls /usr/lib/llvm-*/lib/libclang.so* /usr/lib/*/libclang-[0-9]*.so* /usr/lib/*/libclang.so* /usr/lib64/libclang.so* \
    /opt/homebrew/opt/llvm/lib/libclang.dylib /usr/local/opt/llvm/lib/libclang.dylib >/dev/null 2>&1 ||
    [ -n "${LIBCLANG_PATH:-}" ]
}

if ! command -v cargo >/dev/null 2>&1; then
  echo "error: cargo not found. Install Rust with rustup (https://rustup.rs) and re-run." >&2
  exit 1
fi

# Distribution toolchains lag (Debian 12's rustc is 1.63, which cannot even read an edition 2024
# manifest): compare cargo's version with the crate's rust-version before cargo fails obscurely.
need=$(sed -n 's/^rust-version *= *"\([0-9.]*\)".*/\1/p' Cargo.toml | head -1)
have=$(cargo --version 2>/dev/null | sed -n 's/^cargo \([0-9][0-9.]*\).*/\1/p')
if [ -n "$need" ] && [ -n "$have" ]; then
  older=$(printf '%s\n%s\n' "$need" "$have" | sort -V | head -1)
  if [ "$older" != "$need" ]; then
    echo "error: lightdepth needs Rust $need or newer (edition 2024, let-chains and its dependencies); this cargo is $have ($(command -v cargo))." >&2
    echo "  Distribution packages are often older: install a current toolchain with rustup (https://rustup.rs)," >&2
    echo "  then 'rustup update stable', and make sure ~/.cargo/bin comes first in PATH." >&2
    exit 1
  fi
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
  if ! have_embree; then
    echo "error: libembree-dev is installed but neither /usr/include/embree4/rtcore.h nor /usr/include/embree3/rtcore.h exists" >&2
    exit 1
  fi
  exit 0
fi

if have_embree && have_libclang; then
  exit 0
fi

cat >&2 <<'MSG'
error: lightdepth needs Embree 3 or 4 (headers <embree4/rtcore.h> or <embree3/rtcore.h> and the
libembree4 or libembree3 library) and libclang. Install them with:
  Debian/Ubuntu: apt-get install libembree-dev libclang-dev
  Fedora:        dnf install embree-devel clang-devel
  Arch:          pacman -S embree clang
  macOS:         brew install embree llvm, then set LIBCLANG_PATH=$(brew --prefix llvm)/lib
Elsewhere, set EMBREE_INCLUDE_DIR and EMBREE_LIB_DIR to an Embree install; LIGHTDEPTH_EMBREE=3|4
picks the major version when both are installed.
MSG
exit 1
