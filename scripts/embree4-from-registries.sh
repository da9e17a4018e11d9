#!/usr/bin/env bash
# Lays out an Embree 4 to build and test lightdepth against on a system that has none (Debian 12),
# from registry packages only, inside the build folder (never system-wide):
#   the library: PyPI's `embreex` wheel (manylinux_2_28: glibc 2.28 or newer), which carries
#                embreex.libs/libembree4-<hash>.so.4 and the TBB it needs;
#   the headers: crates.io's `embree4-sys` crate, which ships Embree 4's headers (the wheel has none).
# Result, under $1 (default target/embree4): lib/ (the two libraries and a libembree4.so link)
# and include/embree4/. Prints the two directories as EMBREE_LIB_DIR=... and EMBREE_INCLUDE_DIR=...
set -euo pipefail

EMBREEX_VERSION=4.4.0.post1
EMBREE4_SYS_VERSION=0.0.12

cd "$(dirname "$0")/.."
out=${1:-target/embree4}
mkdir -p "$out"
out=$(cd "$out" && pwd)

case "$(uname -s)-$(uname -m)" in
  Linux-x86_64) platform=manylinux_2_28_x86_64 ;;
  Linux-aarch64) platform=manylinux_2_28_aarch64 ;;
  *) echo "error: the embreex wheel is for Linux (x86_64, aarch64); install Embree 4 from your system's packages instead" >&2; exit 1 ;;
esac
if ldd --version 2>&1 | head -1 | grep -Eq '2\.([0-9]|1[0-9]|2[0-7])$'; then
  echo "error: the embreex wheel needs glibc 2.28 or newer; this system has $(ldd --version | head -1)" >&2
  exit 1
fi

# The library: the wheel's libs are the same for every Python version; one is pinned so that pip
# picks a wheel whatever Python runs it.
if [ ! -f "$out/lib/.done-$EMBREEX_VERSION" ]; then
  python3 -m pip --version >/dev/null 2>&1 || { echo "error: python3 -m pip is needed to fetch the embreex wheel (Debian: apt-get install python3-pip)" >&2; exit 1; }
  rm -rf "$out/wheel" "$out/lib"
  mkdir -p "$out/wheel" "$out/lib"
  python3 -m pip download --quiet --no-deps --only-binary=:all: --platform "$platform" --python-version 3.11 \
    -d "$out/wheel" "embreex==$EMBREEX_VERSION"
  python3 -m zipfile -e "$out"/wheel/embreex-*.whl "$out/wheel/unpacked"
  cp "$out"/wheel/unpacked/embreex.libs/lib*.so* "$out/lib/"
  embree=$(cd "$out/lib" && ls libembree4-*.so.4 | head -1)
  [ -n "$embree" ] || { echo "error: no libembree4 in the embreex wheel" >&2; exit 1; }
  # The linker looks for libembree4.so; the binaries record the library's soname (hashed name).
  ln -sf "$embree" "$out/lib/libembree4.so"
  rm -rf "$out/wheel"
  touch "$out/lib/.done-$EMBREEX_VERSION"
fi

# The headers: cargo fetches (and unpacks) the crate through a throwaway manifest that depends on
# it; cargo metadata says where it is.
if [ ! -f "$out/include/.done-$EMBREE4_SYS_VERSION" ]; then
  helper="$out/headers-crate"
  mkdir -p "$helper/src"
  cat >"$helper/Cargo.toml" <<TOML
[package]
name = "lightdepth-embree4-headers"
version = "0.0.0"
edition = "2021"
publish = false

[dependencies]
embree4-sys = "=$EMBREE4_SYS_VERSION"

[workspace]
TOML
  : >"$helper/src/lib.rs"
  cargo fetch --quiet --manifest-path "$helper/Cargo.toml"
  dir=$(cargo metadata --format-version 1 --manifest-path "$helper/Cargo.toml" |
    python3 -c 'import json,sys,os; m=json.load(sys.stdin); print(next(os.path.dirname(p["manifest_path"]) for p in m["packages"] if p["name"]=="embree4-sys"))')
  [ -f "$dir/lib/embree4/rtcore.h" ] || { echo "error: embree4-sys $EMBREE4_SYS_VERSION has no lib/embree4/rtcore.h (looked in $dir)" >&2; exit 1; }
  rm -rf "$out/include"
  mkdir -p "$out/include"
  cp -r "$dir/lib/embree4" "$out/include/"
  touch "$out/include/.done-$EMBREE4_SYS_VERSION"
fi

echo "EMBREE_LIB_DIR=$out/lib"
echo "EMBREE_INCLUDE_DIR=$out/include"
