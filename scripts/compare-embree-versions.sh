#!/usr/bin/env bash
# Renders small versions of the default, example and validation scenes with an Embree 3 build and
# an Embree 4 build of lightdepth and holds each pair to a tolerance with `lightdepth compare`.
#   scripts/compare-embree-versions.sh EMBREE3_BIN EMBREE4_BIN [OUT_DIR]
# The images use the same seed and sample streams; the two Embrees differ only in the last bits
# of hit points, so the frames must agree to relMSE <= MAX_RELMSE (default 1e-4).
set -euo pipefail
cd "$(dirname "$0")/.."
bin3=$1
bin4=$2
out=${3:-target/embree-versions}
max=${MAX_RELMSE:-1e-4}
size=${SIZE:-160x90}
spp=${SPP:-16}

for b in "$bin3" "$bin4"; do
  [ -x "$b" ] || { echo "error: $b is not an executable lightdepth" >&2; exit 1; }
done
"$bin3" --version | grep -q "Embree 3\." || { echo "error: $bin3 does not run Embree 3: $("$bin3" --version)" >&2; exit 1; }
"$bin4" --version | grep -q "Embree 4\." || { echo "error: $bin4 does not run Embree 4: $("$bin4" --version)" >&2; exit 1; }
rm -rf "$out"
mkdir -p "$out/scenes/validation" "$out/out/validation"

# The validation room's map is not shipped: capture one small map (Embree 3) where the scene's
# relative path finds it, and light both renders with it.
cp scenes/validation/room.toml "$out/scenes/validation/room.toml"
"$bin3" capture "$out/scenes/validation/room.toml" --without-synthetic --at 0.3,1.0,1.3 --size 128x64 --spp 16 -q \
  -o "$out/out/validation/room-map.exr"

failed=0
for scene in scenes/default.toml scenes/example.toml "$out/scenes/validation/room.toml"; do
  name=$(basename "$scene" .toml)
  for v in 3 4; do
    bin=$bin3; [ $v = 4 ] && bin=$bin4
    "$bin" render "$scene" --size "$size" --spp "$spp" -q -o "$out/$name-embree$v.exr"
  done
  echo "== $name ($size, $spp spp): Embree 4 against Embree 3"
  if ! "$bin3" compare "$out/$name-embree4.exr" "$out/$name-embree3.exr" --max-relmse "$max"; then
    failed=1
  fi
done
if [ $failed = 0 ]; then
  echo "Embree 3 and Embree 4 agree on every scene (relMSE <= $max)"
else
  echo "error: Embree 3 and Embree 4 disagree beyond relMSE $max" >&2
  exit 1
fi
