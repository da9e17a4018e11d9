#!/usr/bin/env bash
# make test-farm: the farm's jobs run for real. Starts a one-node Slurm on this machine
# (scripts/slurm-local.sh, which installs Debian's slurm-wlm and munge if missing), installs
# Open Job Description's runner (openjd-cli, from PyPI) into target/openjd-venv, and runs the
# tests that need them (the ignored tests of tests/shots.rs): a 4-frame shot as 2x2 tiles on
# Slurm, stitched by dependent tasks, against the single-machine frames pixel for pixel; a job
# whose tasks fail reported as failed; the same shot through `openjd run`. Slurm is stopped at
# the end, whatever the outcome.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/openjd-venv
if [ ! -x "$venv/bin/openjd" ]; then
    echo "Installing openjd-cli into $venv (PyPI)"
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet openjd-cli
fi
# Built before Slurm starts, so that a build error does not leave the daemons running.
# CARGO_ARGS: the features `make test` builds with (the Makefile passes them), so that nothing
# is built twice.
cargo build --release --quiet ${CARGO_ARGS:-}
cargo test --release --no-run --quiet ${CARGO_ARGS:-} --test shots
trap 'scripts/slurm-local.sh stop' EXIT
scripts/slurm-local.sh start
export SLURM_CONF
SLURM_CONF=$(pwd -P)/target/slurm-local/slurm.conf
LIGHTDEPTH_OPENJD=$(pwd -P)/$venv/bin/openjd cargo test --release ${CARGO_ARGS:-} --test shots -- --ignored
