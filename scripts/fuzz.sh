#!/usr/bin/env bash
# make fuzz: every fuzz target (fuzz/src/targets.rs) under AFL++ for FUZZ_SECONDS each (default
# 180), in-process, under a memory limit (FUZZ_MEMORY_MB, default 2048) so that an allocation
# beyond it aborts and counts as a crash. The inputs AFL++ keeps (its queue, minimized to those
# that add coverage) join fuzz/corpus/TARGET/, crashes and hangs go to fuzz/crashes/TARGET/, and
# a table gives each target's executions, executions per second and crashes. FUZZ_TARGETS names
# a subset; FUZZ_OUT (default target/fuzz) the work folder, so that two campaigns can run side by
# side on disjoint targets. Each target's figures are added to fuzz/campaigns.tsv, the running
# record of how long every loader has been fuzzed in all. Needs cargo-afl (installed with `cargo install cargo-afl` if missing) and builds
# AFL++ once (`cargo afl config --build`).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${FUZZ_SECONDS:-180}
MEMORY_MB=${FUZZ_MEMORY_MB:-2048}
OUT=${FUZZ_OUT:-target/fuzz}
LEDGER=fuzz/campaigns.tsv
# The commit the harness is built from, for the record (later commits do not change the binary).
COMMIT=$(git rev-parse --short HEAD)
if ! cargo afl --version >/dev/null 2>&1; then
    echo "Installing cargo-afl (cargo install cargo-afl)"
    cargo install --locked cargo-afl
fi
# AFL++ itself, built once per Rust version (a second build is refused as "already built").
if ! built=$(cargo afl config --build 2>&1); then
    grep -q "already built" <<<"$built" || { echo "$built"; exit 1; }
fi
(cd fuzz && cargo afl build --release)
BIN=fuzz/target/release/lightdepth-fuzz
ALL=$(sed -n 's/^    ("\([a-z_]*\)", "[^"]*"),$/\1/p' fuzz/src/targets.rs)
TARGETS=${FUZZ_TARGETS:-$ALL}
# AFL++ on a machine it does not own: no CPU pinning, no core-pattern or governor checks.
export AFL_NO_AFFINITY=1 AFL_SKIP_CPUFREQ=1 AFL_I_DONT_CARE_ABOUT_MISSING_CRASHES=1 AFL_NO_UI=1
mkdir -p "$OUT"
printf '%-16s %12s %10s %8s %6s %6s\n' target executions "execs/s" crashes hangs kept > "$OUT/summary.txt"
for t in $TARGETS; do
    rm -rf "$OUT/$t"
    echo "fuzzing $t for ${SECONDS_EACH}s"
    cargo afl fuzz -V "$SECONDS_EACH" -m "$MEMORY_MB" -t 2000 -i "fuzz/corpus/$t" -o "$OUT/$t" -- "$BIN" "$t" \
        > "$OUT/$t.log" 2>&1 || { tail -20 "$OUT/$t.log"; exit 1; }
    stats="$OUT/$t/default/fuzzer_stats"
    execs=$(awk -F' *: *' '$1=="execs_done"{print $2}' "$stats")
    rate=$(awk -F' *: *' '$1=="execs_per_sec"{print $2}' "$stats")
    crashes=$(awk -F' *: *' '$1=="saved_crashes"{print $2}' "$stats")
    hangs=$(awk -F' *: *' '$1=="saved_hangs"{print $2}' "$stats")
    wall=$(awk -F' *: *' '$1=="run_time"{print $2}' "$stats")
    # Keep what found new coverage: the corpus and AFL++'s queue minimized together to the
    # inputs that each add an edge (afl-cmin), by content hash so that reruns do not repeat one;
    # and every crash and hang, for tests/fuzz_corpus.rs to replay. The target's kept inputs are
    # replaced by the minimized set, which covers them (their coverage is the queue's start).
    rm -rf "$OUT/$t/all" "$OUT/$t/min"
    mkdir -p "$OUT/$t/all"
    cp "$OUT/$t"/default/queue/id:* "$OUT/$t/all/" 2>/dev/null || true
    cargo afl cmin -m "$MEMORY_MB" -t 2000 -i "$OUT/$t/all" -o "$OUT/$t/min" -- "$BIN" "$t" > "$OUT/$t.cmin.log" 2>&1 ||
        { tail -20 "$OUT/$t.cmin.log"; exit 1; }
    kept=$(ls "$OUT/$t/min" | wc -l)
    rm -f fuzz/corpus/"$t"/q_*
    for f in "$OUT/$t"/min/*; do
        [ -f "$f" ] || continue
        h=$(sha256sum "$f" | cut -c1-16)
        ls fuzz/corpus/"$t"/*"$h"* >/dev/null 2>&1 || cp "$f" "fuzz/corpus/$t/q_$h"
    done
    printf '%-16s %12s %10s %8s %6s %6s\n' "$t" "$execs" "$rate" "$crashes" "$hangs" "$kept" >> "$OUT/summary.txt"
    [ -f "$LEDGER" ] || printf 'target\tcommit\tseconds\texecutions\tcrashes\thangs\n' > "$LEDGER"
    printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$t" "$COMMIT" "$wall" "$execs" "$crashes" "$hangs" >> "$LEDGER"
    for kind in crashes hangs; do
        for f in "$OUT/$t"/default/$kind/id:*; do
            [ -f "$f" ] || continue
            mkdir -p "fuzz/crashes/$t"
            cp "$f" "fuzz/crashes/$t/${kind%es}_$(sha256sum "$f" | cut -c1-16)"
        done
    done
done
cat "$OUT/summary.txt"
