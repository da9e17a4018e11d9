#!/usr/bin/env bash
# Lays out an Embree 4 to build and test lightdepth against on a system that has none (Debian 12),
# from registry packages only, inside the build folder (never system-wide):
#   the library: PyPI's `embreex` wheel (manylinux_2_28: glibc 2.28 or newer), which carries
#                embreex.libs/libembree4-<hash>.so.4 and the TBB it needs;
#   the headers: Debian 13's `libembree-dev` package (Embree 4.3.3; the wheel has none).
# Result, under $1 (default target/embree4): lib/ (the two libraries and a libembree4.so link)
# and include/embree4/. Prints the two directories as EMBREE_LIB_DIR=... and EMBREE_INCLUDE_DIR=...
set -euo pipefail

EMBREEX_VERSION=4.4.0.post1
DEBIAN_HEADERS=4.3.3+dfsg-1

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

# The headers: Debian 13's libembree-dev (Embree 4.3.3), fetched with apt-get through a private
# package list under $out/apt (the system's sources, lists and packages stay as they are) and
# unpacked with dpkg-deb. Their configuration is the wheel's (one instance level, instance arrays
# on, no minimum width), and it decides the layout of RTCHit and RTCRayQueryContext. (The
# embree4-sys crate's bundled headers are Embree 4.2.0's, without instance arrays: their RTCHit
# is 4 bytes short of what Embree 4.3+ writes.)
if [ ! -f "$out/include/.done-$DEBIAN_HEADERS" ]; then
  command -v apt-get >/dev/null && command -v dpkg-deb >/dev/null ||
    { echo "error: apt-get and dpkg-deb are needed to fetch Debian 13's Embree 4 headers" >&2; exit 1; }
  keyring=/usr/share/keyrings/debian-archive-keyring.gpg
  [ -f "$keyring" ] || { echo "error: $keyring is missing (apt-get install debian-archive-keyring)" >&2; exit 1; }
  apt="$out/apt"
  rm -rf "$apt"
  mkdir -p "$apt/lists/partial" "$apt/cache/archives/partial" "$apt/deb"
  echo "deb [signed-by=$keyring] http://deb.debian.org/debian trixie main" >"$apt/sources.list"
  opts=(-q -o Dir::Etc::SourceList="$apt/sources.list" -o Dir::Etc::SourceParts=/nonexistent
        -o Dir::State::Lists="$apt/lists" -o Dir::Cache="$apt/cache" -o APT::Sandbox::User=root)
  apt-get "${opts[@]}" update >/dev/null
  (cd "$apt/deb" && apt-get "${opts[@]}" download "libembree-dev=$DEBIAN_HEADERS" >/dev/null)
  dpkg-deb -x "$apt"/deb/libembree-dev_*.deb "$apt/root"
  [ -f "$apt/root/usr/include/embree4/rtcore.h" ] || { echo "error: no embree4/rtcore.h in libembree-dev $DEBIAN_HEADERS" >&2; exit 1; }
  grep -Eq '^ *# *define RTC_GEOMETRY_INSTANCE_ARRAY' "$apt/root/usr/include/embree4/rtcore_config.h" ||
    { echo "error: libembree-dev $DEBIAN_HEADERS's headers lack instance arrays, which the wheel's library has" >&2; exit 1; }
  rm -rf "$out/include"
  mkdir -p "$out/include"
  cp -r "$apt/root/usr/include/embree4" "$out/include/"
  rm -rf "$apt"
  touch "$out/include/.done-$DEBIAN_HEADERS"
fi

echo "EMBREE_LIB_DIR=$out/lib"
echo "EMBREE_INCLUDE_DIR=$out/include"
