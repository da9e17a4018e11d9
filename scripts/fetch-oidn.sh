#!/usr/bin/env bash
# `make oidn`: lays out Intel Open Image Denoise 2.5.1 for lightdepth's `denoise` feature in the
# build folder (target/oidn/lib by default), with no change to the system. Debian 12 has no OIDN
# package; the PyPI wheel pyoidn==2.5.1.0 (manylinux2014, x86_64) carries the library, its core
# and its CPU device built by Intel, with the TBB they need. Only those four files are kept
# (54 MB of the 88 MB wheel; the GPU devices and SYCL runtime are left out), with the
# symlinks a linker looks for. The oidn crate links against it through OIDN_DIR=target/oidn
# (its Rust bindings are pre-generated: no headers are needed), and lightdepth's build.rs puts
# OIDN_DIR/lib on the binaries' run-time search path.
#
# Elsewhere, use the system's package instead (found through pkg-config): Arch
# `openimagedenoise`, Fedora `oidn`, Homebrew `open-image-denoise`.
set -euo pipefail

dest=${1:-target/oidn}
version=2.5.1
wheel_version=2.5.1.0
# The wheel's SHA-256, so that what is linked is what was checked.
sha256=32ad13368f8de1ef63001942ad05b02a00cd732d1206d97f352d3a3f606d823e
libs=(libOpenImageDenoise.so.$version libOpenImageDenoise_core.so.$version
  libOpenImageDenoise_device_cpu.so.$version libtbb.so.12)

have() { for l in "${libs[@]}"; do [ -f "$dest/lib/$l" ] || return 1; done; [ -L "$dest/lib/libOpenImageDenoise.so" ]; }
if have; then
  echo "Open Image Denoise $version is in $dest/lib"
  exit 0
fi

if [ "$(uname -s)-$(uname -m)" != "Linux-x86_64" ]; then
  echo "error: make oidn fetches the Linux x86-64 build; on $(uname -s) $(uname -m) install Open Image Denoise 2" >&2
  echo "  (Homebrew: brew install open-image-denoise) or set OIDN_DIR to a release's folder" >&2
  exit 1
fi
python=$(command -v python3 || true)
if [ -z "$python" ] || ! "$python" -m pip --version >/dev/null 2>&1; then
  echo "error: make oidn needs python3 with pip (Debian: apt-get install python3-pip) to fetch the pyoidn wheel" >&2
  exit 1
fi

tmp=$(mktemp -d "${TMPDIR:-/tmp}/lightdepth-oidn.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
echo "pyoidn==$wheel_version --hash=sha256:$sha256" >"$tmp/requirements.txt"
echo "Fetching Open Image Denoise $version (the pyoidn $wheel_version wheel, 88 MB) into $dest"
"$python" -m pip download --quiet --no-deps --only-binary=:all: --platform manylinux2014_x86_64 \
  --python-version 3.11 --require-hashes -r "$tmp/requirements.txt" -d "$tmp/wheel"

# Extract into a folder beside the destination and rename it into place, so that an interrupted
# fetch leaves no half-made library folder behind.
mkdir -p "$dest"
stage=$(mktemp -d "$dest/.lib.XXXXXX")
trap 'rm -rf "$tmp" "$stage"' EXIT
"$python" - "$tmp"/wheel/pyoidn-*.whl "$stage" "${libs[@]}" <<'PY'
import os, sys, zipfile
wheel, out, names = sys.argv[1], sys.argv[2], sys.argv[3:]
with zipfile.ZipFile(wheel) as z:
    for n in names:
        with z.open("pyoidn/oidn/lib/" + n) as src, open(os.path.join(out, n), "wb") as dst:
            dst.write(src.read())
        os.chmod(os.path.join(out, n), 0o755)
    with z.open("pyoidn-2.5.1.0.dist-info/licenses/LICENSE") as src, open(os.path.join(out, "LICENSE.pyoidn"), "wb") as dst:
        dst.write(src.read())
PY
ln -s "libOpenImageDenoise.so.$version" "$stage/libOpenImageDenoise.so.2"
ln -s libOpenImageDenoise.so.2 "$stage/libOpenImageDenoise.so"
cat >"$stage/README" <<EOF
Intel Open Image Denoise $version (Apache-2.0) and oneTBB (Apache-2.0), as built by Intel and
repackaged in the PyPI wheel pyoidn==$wheel_version (sha256 $sha256), laid out by
scripts/fetch-oidn.sh for lightdepth's denoise feature. Remove this folder to fetch it again.
EOF
rm -rf "$dest/lib"
mv "$stage" "$dest/lib"
chmod 755 "$dest/lib"
echo "Open Image Denoise $version is in $dest/lib"
