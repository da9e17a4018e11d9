#!/usr/bin/env bash
# Builds a profile-guided lightdepth (`make pgo`): an instrumented build, three small training
# renders of the default scene (light-depth, directional and full lighting), then the optimized
# build, into target/pgo/ (the usual target/ builds are left alone). Needs llvm-profdata from
# the LLVM of the rustc in use: rustup's `llvm-tools` component, added here if rustup is there.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo=${CARGO:-cargo}
dir=$PWD/target/pgo

host=$(rustc -vV | sed -n 's/^host: //p')
profdata=${LLVM_PROFDATA:-$(rustc --print sysroot)/lib/rustlib/$host/bin/llvm-profdata}
if [ ! -x "$profdata" ] && [ -z "${LLVM_PROFDATA:-}" ] && command -v rustup >/dev/null 2>&1; then
  echo "lightdepth pgo: adding rustup's llvm-tools component (llvm-profdata)"
  rustup component add llvm-tools || true
fi
if [ ! -x "$profdata" ]; then
  echo "error: lightdepth pgo: $profdata not found. It must come from the LLVM that rustc uses:" >&2
  echo "       rustup component add llvm-tools, or set LLVM_PROFDATA. 'make build' needs none of this." >&2
  exit 1
fi

# RUSTFLAGS replaces the target-cpu of .cargo/config.toml, so it is repeated here.
flags=${RUSTFLAGS:--C target-cpu=native}
rm -rf "$dir/profiles" "$dir/train"
mkdir -p "$dir/train"
RUSTFLAGS="$flags -C profile-generate=$dir/profiles" \
  "$cargo" build --release --bin lightdepth --target-dir "$dir/instrumented"
for lighting in light-depth directional full; do
  LLVM_PROFILE_FILE="$dir/profiles/%p-%m.profraw" "$dir/instrumented/release/lightdepth" render \
    scenes/default.toml --lighting "$lighting" --size 320x180 --spp 16 -o "$dir/train/$lighting.exr"
done
"$profdata" merge -o "$dir/merged.profdata" "$dir/profiles"
RUSTFLAGS="$flags -C profile-use=$dir/merged.profdata" \
  "$cargo" build --release --bin lightdepth --target-dir "$dir"
echo "lightdepth pgo: built $dir/release/lightdepth"
