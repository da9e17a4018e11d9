#!/usr/bin/env bash
# How much a model placed a little off the photograph costs: renders the Blender fixture room
# (scenes/validation/blender_room.toml, its panorama's depth from the model, lit by the clean
# 4096-spp capture of the same room and its table, scenes/maps/room.exr, with the table's boxes
# from scenes/default.toml added to the model: Blender's 32-spp panorama has bright speckles whose
# displacement would swamp the measurement) with its [map]
# origin moved by 2, 5 and 10 cm and its rotation turned by 1 and 3 degrees about the vertical
# (the model is then that far off the photograph, the CG objects stay on the model), and compares
# each with the correctly registered render: relMSE over the CG objects (mask A) and over the rest
# of the frame (the floor with the objects' shadows and contact, the walls), with the same two
# between two seeds of the registered render as the noise floor. DEPTH=map uses the panorama's own
# Blender depth instead of the model's (the map's depth then disagrees with the moved model).
#
#   scripts/misregistration.sh [OUT]        (default out/misregistration; about 3 minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/misregistration}
SIZE=${SIZE:-160x90}
SPP=${SPP:-256}
DEPTH=${DEPTH:-meshes}
BIN=${BIN:-target/release/lightdepth}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT"
SRC=scenes/validation/blender_room.toml
MAP="$(pwd)/scenes/maps/room.exr"
# The table of scenes/default.toml: from its first [[mesh]] "table_top" to the ceiling.
TABLE=$(awk '/^name = "table_top"/{on=1} /^name = "ceiling"/{on=0} on' scenes/default.toml | sed -e '$d' -e '/^material/d')

scene() { # NAME ORIGIN ROTATION
  local f="$OUT/$1.toml"
  sed -e "s|^origin = .*|origin = [$2]|" -e "s|^rotation = .*|rotation = [$3]|" \
      -e "s|\"../maps/room_blender5.exr\"|\"$MAP\"|" "$SRC" > "$f"
  printf '\n[[mesh]]\n%s\n' "$TABLE" >> "$f"
  if [ "$DEPTH" = map ]; then sed -i -e 's|^depth = "meshes".*|depth_channel = "A"|' "$f"; fi
  echo "$f"
}
render() { # NAME ORIGIN ROTATION [SEED]
  "$BIN" render "$(scene "$1" "$2" "$3")" -o "$OUT/$1.exr" --size "$SIZE" --spp "$SPP" --seed "${4:-0}" -q
}
relmse() { # TEST MASK
  "$BIN" compare "$OUT/$1.exr" "$OUT/registered.exr" --mask "$2" | awk '$1 == "relmse" { print $2 }'
}

render registered "0.4, 0.2, 1.5" "0.0, 0.0, 0.0"
render seed1 "0.4, 0.2, 1.5" "0.0, 0.0, 0.0" 1
render shift2 "0.42, 0.2, 1.5" "0.0, 0.0, 0.0"
render shift5 "0.45, 0.2, 1.5" "0.0, 0.0, 0.0"
render shift10 "0.5, 0.2, 1.5" "0.0, 0.0, 0.0"
render shift10z "0.4, 0.2, 1.6" "0.0, 0.0, 0.0"
render turn1 "0.4, 0.2, 1.5" "0.0, 0.0, 1.0"
render turn3 "0.4, 0.2, 1.5" "0.0, 0.0, 3.0"

echo "| model off the photograph (depth: $DEPTH) | relMSE, CG objects | relMSE, the rest |"
echo "|---|---|---|"
for r in "seed1:none (another seed: the noise floor)" "shift2:2 cm along x" "shift5:5 cm along x" \
         "shift10:10 cm along x" "shift10z:10 cm up" "turn1:1° about the vertical" "turn3:3° about the vertical"; do
  name=${r%%:*}; what=${r#*:}
  echo "| $what | $(relmse "$name" A) | $(relmse "$name" '!A') |"
done
