#!/usr/bin/env bash
# Renders the default, example, validation and Mitsuba scenes in each lighting mode with two
# lightdepth binaries and says whether every pair of EXRs is byte-identical: the check that a
# change meant to keep behaviour (a refactor, a build setting) kept every image.
#
#   scripts/same_images.sh OLD_BINARY NEW_BINARY [OUT_DIR]
#
# Small frames (160x90, 16 spp, fixed seed) keep it to about a minute on 2 cores; the EXR
# header names no render time, so identical films give identical files. Exit 1 if any differ.
set -euo pipefail
old=${1:?usage: same_images.sh OLD_BINARY NEW_BINARY [OUT_DIR]}
new=${2:?usage: same_images.sh OLD_BINARY NEW_BINARY [OUT_DIR]}
out=$(realpath -m "${3:-out/same_images}")
old=$(realpath "$old")
new=$(realpath "$new")
cd "$(dirname "$0")/.."
mkdir -p "$out"
# The validation room's map is captured, not shipped (the old binary captures it, once).
if [ ! -f out/validation/room-map.exr ]; then
  mkdir -p out/validation
  "$old" capture scenes/validation/room.toml --without-synthetic --at 0.3,1.0,1.3 \
    --size 256x128 --spp 64 -o out/validation/room-map.exr >/dev/null
fi
differ=0
total=0
for scene in scenes/default.toml scenes/example.toml scenes/validation/room.toml scenes/mitsuba_compare.toml; do
  modes="light-depth directional full"
  [ "$scene" = scenes/mitsuba_compare.toml ] && modes="full"
  for mode in $modes; do
    name=$(basename "$scene" .toml)-$mode
    for which in old new; do
      bin=$old; [ $which = new ] && bin=$new
      "$bin" render "$scene" --lighting "$mode" --size 160x90 --spp 16 --seed 7 -q \
        -o "$out/$name.$which.exr"
    done
    total=$((total + 1))
    if cmp -s "$out/$name.old.exr" "$out/$name.new.exr"; then
      echo "same      $name"
    else
      echo "DIFFERENT $name"
      differ=$((differ + 1))
    fi
  done
done
# The capture command too: the empty room as a small map, by each binary.
for which in old new; do
  bin=$old; [ $which = new ] && bin=$new
  "$bin" capture scenes/validation/room.toml --without-synthetic --at 0.3,1.0,1.3 \
    --size 128x64 --spp 16 -q -o "$out/capture.$which.exr"
done
total=$((total + 1))
# (Maps written before their blocks were stored in order may hold the same pixels in
# another block order: then the pixels are compared, exactly.)
if cmp -s "$out/capture.old.exr" "$out/capture.new.exr"; then echo "same      capture"
elif "$new" compare "$out/capture.new.exr" "$out/capture.old.exr" --max-relmse 0 2>/dev/null |
    grep -q '^max        0.000000e0$'; then echo "same      capture (pixels; blocks in another order)"
else echo "DIFFERENT capture"; differ=$((differ + 1)); fi
echo "$((total - differ)) of $total renders byte-identical"
[ "$differ" -eq 0 ]
