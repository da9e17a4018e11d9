#!/usr/bin/env bash
# Embree 3, Embree 4 and the pure-Rust BVH side by side on the Stanford dragon, single-threaded:
# the `LIGHTDEPTH_BENCH_QUICK=engines` cases of benches/intersect.rs (closest hit incoherent,
# coherent 16-ray packets, occlusion through the visibility filter, the wrapper against bare
# Embree calls). One binary links one Embree, so the Embree 3 and Embree 4 bench builds run
# alternately, ROUNDS times (default 5), each run taking the best of 7 interleaved passes per
# contender; the summary gives each contender's median over the rounds and the medians of the
# paired (same round) ratios.
#   make bench-engines            (fetches the dragon and the Embree 4 of make test-embree4)
# EXTRA_ENV="NAME=VALUE" adds a third contender: the Embree 4 build run with that environment.
# FRAMES=N (N > 0) then times the default frame (scenes/default.toml, 640x360, 64 spp, every core)
# N times on each of Embree 3, Embree 4 and the BVH, alternating, with the two release builds'
# `lightdepth render`, and gives medians and paired ratios.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${ROUNDS:-5}
e4dir=${EMBREE4_DIR:-$PWD/target/embree4}
cargo=${CARGO:-cargo}

bench_exe() { # prints the intersect bench executable a `cargo bench --no-run` built
  "$@" bench --bench intersect --no-run 2>&1 | tee /dev/stderr | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1
}
exe3=$(bench_exe "$cargo")
exe4=$(LIGHTDEPTH_EMBREE=4 EMBREE_INCLUDE_DIR="$e4dir/include" EMBREE_LIB_DIR="$e4dir/lib" \
  CARGO_TARGET_DIR="$PWD/target/embree4-build" bench_exe "$cargo")
[ -x "$exe3" ] && [ -x "$exe4" ] || { echo "error: bench builds not found ($exe3, $exe4)" >&2; exit 1; }

log=$(mktemp)
for r in $(seq 1 "$rounds"); do
  echo "round $r of $rounds" >&2
  LIGHTDEPTH_BENCH_QUICK=engines "$exe3" 2>/dev/null | sed "s/^/$r b3 /" >>"$log"
  LIGHTDEPTH_BENCH_QUICK=engines "$exe4" 2>/dev/null | sed "s/^/$r b4 /" >>"$log"
  if [ -n "${EXTRA_ENV:-}" ]; then
    env $EXTRA_ENV LIGHTDEPTH_BENCH_QUICK=engines "$exe4" 2>/dev/null | sed "s/^/$r b4x /" >>"$log"
  fi
done

python3 - "$log" "${EXTRA_ENV:-}" <<'PY'
import sys, statistics as st, collections
log, extra = sys.argv[1], sys.argv[2]
v = collections.defaultdict(dict)   # (case, contender) -> round -> Mrays/s
for line in open(log):
    rnd, build, tag, case, name, rate = line.split()
    if tag != "ENGINE":
        continue
    if name == "bvh":
        name = "bvh(" + {"b3": "e3 build", "b4": "e4 build", "b4x": "extra build"}[build] + ")"
    elif build == "b4x":
        name = name + "+" + extra
    v[(case, name)][int(rnd)] = float(rate)
cases = list(dict.fromkeys(c for c, _ in v))
def med(case, name): return st.median(v[(case, name)].values())
def ratio(case, a, b):
    ra, rb = v.get((case, a)), v.get((case, b))
    if not ra or not rb: return None
    return st.median(ra[k] / rb[k] for k in ra if k in rb)
for case in cases:
    names = [n for c, n in v if c == case]
    print(f"{case}: " + ", ".join(f"{n} {med(case, n):.3f}" for n in names) + " Mrays/s (median)")
    pairs = [("embree4", "embree3"), ("bvh(e3 build)", "embree3"), ("bvh(e4 build)", "embree4"),
             ("wrapper-embree3", "raw-embree3"), ("wrapper-embree4", "raw-embree4")]
    if extra:
        pairs.append(("embree4+" + extra, "embree4"))
    out = [f"{a}/{b} {x:.3f}" for a, b in pairs if (x := ratio(case, a, b)) is not None]
    if out:
        print("    paired ratios (median): " + ", ".join(out))
PY
rm -f "$log"

frames=${FRAMES:-0}
if [ "$frames" -gt 0 ]; then
  "$cargo" build --release --quiet
  LIGHTDEPTH_EMBREE=4 EMBREE_INCLUDE_DIR="$e4dir/include" EMBREE_LIB_DIR="$e4dir/lib" \
    CARGO_TARGET_DIR="$PWD/target/embree4-build" "$cargo" build --release --quiet
  bin3=target/release/lightdepth
  bin4=target/embree4-build/release/lightdepth
  out=$(mktemp -d)
  times=$(mktemp)
  for r in $(seq 1 "$frames"); do
    for c in "embree3 $bin3 embree" "embree4 $bin4 embree" "bvh $bin3 bvh"; do
      set -- $c
      t0=$(date +%s.%N)
      "$2" render scenes/default.toml --accel "$3" -q -o "$out/$1.exr"
      t1=$(date +%s.%N)
      echo "$r $1 $(awk "BEGIN { print $t1 - $t0 }")" >>"$times"
    done
    echo "frame round $r of $frames: $(tail -3 "$times" | awk '{printf "%s %.2f s  ", $2, $3}')" >&2
  done
  python3 - "$times" <<'PY'
import sys, statistics as st, collections
t = collections.defaultdict(dict)
for line in open(sys.argv[1]):
    r, name, sec = line.split()
    t[name][int(r)] = float(sec)
print("default frame (640x360, 64 spp, all cores): " + ", ".join(f"{n} {st.median(v.values()):.2f} s" for n, v in t.items()) + " (median)")
def ratio(a, b): return st.median(t[a][k] / t[b][k] for k in t[a])
print(f"    paired time ratios (median): embree4/embree3 {ratio('embree4', 'embree3'):.3f}, bvh/embree3 {ratio('bvh', 'embree3'):.3f}, bvh/embree4 {ratio('bvh', 'embree4'):.3f}")
PY
  rm -rf "$out" "$times"
fi
