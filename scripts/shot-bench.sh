#!/bin/bash
# The per-frame cost of a shot, for BENCHMARKS.md: scenes/shot.toml with the Stanford dragon
# (871k triangles, still) standing on the table, rendered as a moving shot (camera and red ball
# keyed, as shipped) and as a camera-only shot (the ball held at its first pose). The marginal
# cost of a frame is (time of FRAMES frames - time of 1 frame) / (FRAMES - 1), so the map, the
# room tables and the first build are left out; each binary given is run on both shots, the
# runs interleaved, RUNS times, and the medians printed.
#
#   scripts/shot-bench.sh [LIGHTDEPTH_BINARY ...]     (default: target/release/lightdepth)
#   RUNS=3 FRAMES=6 SIZE=320x180 SPP=4 THREADS=2 ACCEL=embree
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${RUNS:-3} FRAMES=${FRAMES:-6} SIZE=${SIZE:-320x180} SPP=${SPP:-4} THREADS=${THREADS:-2}
ACCEL=${ACCEL:-embree}
bins=("$@")
[ ${#bins[@]} -gt 0 ] || bins=(target/release/lightdepth)
benches/fetch_dragon.sh >/dev/null
out=target/shot-bench
mkdir -p "$out"

python3 - "$PWD" "$out" <<'EOF'
import re, sys
root, out = sys.argv[1], sys.argv[2]
text = open(f"{root}/scenes/shot.toml").read().replace('"maps/', f'"{root}/scenes/maps/')
dragon = f'''
[[mesh]]
name = "dragon"
class = "synthetic"
material = "gold"
file = "{root}/data/dragon_vrip.ply.gz"
rotate = [90.0, 0.0, 0.0]
scale = 3.0
translate = [-0.45, 0.35, 0.58]
'''
open(f"{out}/moving.toml", "w").write(text + dragon)
# The camera-only shot: the red ball's keys become its static placement at frame 1.
keys = re.compile(r'interpolation = "smooth"\n\n\[\[mesh\.key\]\]\nframe = 1\ntranslate = (\[[^]]*\])\n'
                  r'rotate = \[[^]]*\]\n\n\[\[mesh\.key\]\]\n(?:[^\n]+\n)+')
still, n = keys.subn(lambda m: f"translate = {m.group(1)}\n", text)
assert n == 1, "scenes/shot.toml: the red ball's keys were not found"
open(f"{out}/camera.toml", "w").write(still + dragon)
EOF

# Seconds for `render SCENE --frames 1-N`.
render() {
    local bin=$1 scene=$2 n=$3 t0 t1
    t0=$(date +%s.%N)
    "$bin" render "$scene" --frames "1-$n" -o "$out/f.####.exr" --size "$SIZE" --spp "$SPP" \
        --threads "$THREADS" --accel "$ACCEL" -q
    t1=$(date +%s.%N)
    echo "$t1 - $t0" | bc -l
}

results="$out/results.tsv"
: >"$results"
for run in $(seq "$RUNS"); do
    for bin in "${bins[@]}"; do
        for shot in camera moving; do
            one=$(render "$bin" "$out/$shot.toml" 1)
            many=$(render "$bin" "$out/$shot.toml" "$FRAMES")
            per=$(echo "($many - $one) / ($FRAMES - 1)" | bc -l)
            printf '%s\t%s\t%s\t%.3f\t%.3f\t%.3f\n' "$run" "$bin" "$shot" "$one" "$many" "$per" | tee -a "$results"
        done
    done
done
echo "medians (seconds a frame, beyond the first; $FRAMES frames at $SIZE, $SPP spp, $THREADS threads, $ACCEL):"
python3 - "$results" <<'EOF'
import statistics, sys
rows = [l.split("\t") for l in open(sys.argv[1]).read().splitlines()]
for key in dict.fromkeys((r[1], r[2]) for r in rows):
    per = [float(r[5]) for r in rows if (r[1], r[2]) == key]
    first = [float(r[3]) for r in rows if (r[1], r[2]) == key]
    print(f"  {key[0]}  {key[1]:7s} {statistics.median(per):.3f} s a frame (first frame {statistics.median(first):.2f} s)")
EOF
