#!/usr/bin/env bash
# A real, single-node Slurm cluster on this machine, for `make test-farm`: the render farm job is
# tested against Debian's own slurmctld, slurmd and munged rather than a mock, so that sbatch
# arrays, dependencies and exit codes behave as they do on a real farm.
#
#   scripts/slurm-local.sh start    install slurm-wlm and munge if missing, start the daemons,
#                                   wait until the node is idle, print the SLURM_CONF to export
#   scripts/slurm-local.sh stop     stop the daemons that `start` started
#   scripts/slurm-local.sh status   say which daemons run, and show sinfo
#
# Everything lives in one state folder, $SLURM_LOCAL_DIR (default target/slurm-local in the
# repository): slurm.conf, the munge key and socket, state, spool, logs and pid files. Nothing in
# /etc/slurm or the system's munge is read or changed, so a system Slurm is left alone (only its
# ports must be free: SLURM_LOCAL_PORT, default 6817, is slurmctld's and the next one slurmd's).
# The daemons run as root (SlurmUser=root). There is no accounting database, so sacct does not
# work: use squeue, `scontrol show job` (finished jobs stay there for MinJobAge, 300 s) or the
# jobs' output files, and log/jobcomp.log, where each finished job is written with its state and
# exit code. slurmctld starts with a clear state (-c), so each fresh start has an empty queue (job
# ids carry on from the last run); `start` while it runs changes nothing.
# A job whose dependency can never be satisfied (afterok or aftercorr on a task that failed) stays
# pending with Reason=DependencyNeverSatisfied, as on a stock Slurm; with
# SLURM_LOCAL_KILL_INVALID_DEPEND=1 it is cancelled instead (DependencyParameters=
# kill_invalid_depend; it acts on dependencies that fail after it is set, not on jobs already
# pending). SLURM_LOCAL_TIMEOUT (default 60) is how many seconds `start` waits for the node to be
# idle. `status` exits 0 only when all three daemons run. `start` needs root: slurmd does.
# The daemons' logs say that mpi/pmix cannot load libpmix: harmless, as no job here uses MPI.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd -P)
dir=${SLURM_LOCAL_DIR:-$root/target/slurm-local}
port=${SLURM_LOCAL_PORT:-6817}
timeout=${SLURM_LOCAL_TIMEOUT:-60}

usage() {
  echo "usage: $0 start|stop|status   (state folder: \$SLURM_LOCAL_DIR, default target/slurm-local)" >&2
  exit 2
}
[ $# -eq 1 ] || usage

case $dir in /*) ;; *) dir=$PWD/$dir ;; esac
case $dir in
  *[[:space:]]*) echo "error: the state folder '$dir' has a space in its path, which slurm.conf cannot hold" >&2; exit 1 ;;
esac

conf=$dir/slurm.conf
socket=$dir/run/munge.socket
# Unix socket paths are limited to 107 bytes.
if [ ${#socket} -gt 100 ]; then
  echo "error: $socket is too long for a Unix socket; set SLURM_LOCAL_DIR to a shorter path" >&2
  exit 1
fi
export SLURM_CONF=$conf

node=$(hostname -s 2>/dev/null || true)
[ -n "$node" ] || node=localhost

# name:pid file, in the order they are started.
daemons=("munged:$dir/munge/munged.pid" "slurmctld:$dir/run/slurmctld.pid" "slurmd:$dir/run/slurmd.pid")
pidfile_of() { local d; for d in "${daemons[@]}"; do [ "${d%%:*}" = "$1" ] && echo "${d#*:}"; done; }

# The pid of a daemon that `start` started and that still runs, or nothing: the pid in its pid
# file, only if that process is still the daemon of that name (a pid can be reused).
running_pid() {
  local f pid
  f=$(pidfile_of "$1")
  [ -s "$f" ] || return 1
  pid=$(tr -dc 0-9 <"$f")
  [ -n "$pid" ] && [ -r "/proc/$pid/comm" ] && [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$1" ] || return 1
  echo "$pid"
}

port_in_use() { (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }

show_logs() {
  local f
  for f in "$dir"/log/munged.log "$dir"/log/slurmctld.log "$dir"/log/slurmd.log; do
    [ -f "$f" ] || continue
    echo "--- last lines of $f" >&2
    tail -n 15 "$f" >&2
  done
}

fail() {
  echo "error: $*" >&2
  show_logs
  echo "(scripts/slurm-local.sh stop stops the daemons that did start)" >&2
  exit 1
}

install_if_missing() {
  local missing=() t
  for t in slurmctld slurmd sbatch munged; do
    command -v "$t" >/dev/null 2>&1 || PATH=$PATH:/usr/sbin:/sbin command -v "$t" >/dev/null 2>&1 || missing+=("$t")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "error: ${missing[*]} not found, and there is no apt-get here: install Slurm (slurmctld, slurmd, the client commands) and MUNGE" >&2
    exit 1
  fi
  local sudo=()
  [ "$(id -u)" -eq 0 ] || sudo=(sudo)
  echo "${missing[*]} not found: installing Debian's slurm-wlm and munge (apt-get install -y --no-install-recommends slurm-wlm munge)"
  # Services are not started by the packages where policy-rc.d forbids it (containers); where they
  # are, the system's munged and slurm units are independent of this cluster.
  if ! "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge; then
    echo "apt-get install failed; updating the package lists and trying once more"
    "${sudo[@]}" apt-get update
    "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge
  fi
}

# This machine's CPUs and memory as slurmd itself sees them (so that the node is not drained for
# claiming more than it has), or, failing that, from nproc and /proc/meminfo.
node_hardware() {
  local line
  line=$(slurmd -C 2>/dev/null | grep -m1 '^NodeName=' || true)
  if [ -n "$line" ]; then
    # Keep CPUs, Boards, SocketsPerBoard, CoresPerSocket, ThreadsPerCore and RealMemory.
    echo "$line" | tr ' ' '\n' | grep -E '^(CPUs|Boards|SocketsPerBoard|CoresPerSocket|ThreadsPerCore|RealMemory)=' | tr '\n' ' ' | sed 's/ $//'
  else
    echo "CPUs=$(nproc) RealMemory=$(awk '/^MemTotal:/ { print int($2 / 1024) }' /proc/meminfo)"
  fi
}

write_conf() {
  local hw dependency_parameters=""
  hw=$(node_hardware)
  if [ "${SLURM_LOCAL_KILL_INVALID_DEPEND:-0}" = 1 ]; then
    dependency_parameters=DependencyParameters=kill_invalid_depend
  fi
  [ -f "$dir/plugstack.conf" ] || : >"$dir/plugstack.conf"
  cat >"$conf.new" <<EOF
# Written by scripts/slurm-local.sh start: a one-node cluster whose files all live in $dir.
ClusterName=lightdepth-local
SlurmctldHost=localhost
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
PlugStackConfig=$dir/plugstack.conf
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/log/jobcomp.log
MpiDefault=none
MailProg=/bin/true
SwitchType=switch/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
# Schedule at once: the main loop and backfill every second, no batching delay.
SchedulerParameters=sched_interval=1,bf_interval=1,sched_min_interval=0,batch_sched_delay=0
$dependency_parameters
# Short timeouts, so that start-up and failures are quick; finished jobs stay visible to
# scontrol show job for MinJobAge seconds.
SlurmctldTimeout=10
SlurmdTimeout=10
MessageTimeout=5
TCPTimeout=2
KillWait=2
WaitTime=0
InactiveLimit=0
MinJobAge=300
ReturnToService=2
NodeName=$node NodeAddr=127.0.0.1 $hw State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
  mv "$conf.new" "$conf"
}

start_munged() {
  local key=$dir/munge/munge.key
  if [ ! -s "$key" ]; then
    echo "creating a munge key in $key"
    (umask 077; if command -v mungekey >/dev/null 2>&1; then
        mungekey --create --keyfile="$key"
      else
        dd if=/dev/urandom of="$key" bs=1024 count=1 status=none
      fi)
  fi
  chmod 600 "$key"
  rm -f "$socket"
  munged --socket="$socket" --key-file="$key" --pid-file="$dir/munge/munged.pid" \
    --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munged.seed" ||
    fail "munged did not start"
}

# Waits until the daemon's pid file names a live process of that name.
wait_for_pid() {
  local _
  for _ in $(seq 1 100); do
    running_pid "$1" >/dev/null && return 0
    sleep 0.1
  done
  fail "$1 did not start (no live process in $(pidfile_of "$1"))"
}

node_state() { sinfo -h -n "$node" -o %t 2>/dev/null | head -1; }

cmd_start() {
  if [ "$(id -u)" -ne 0 ]; then
    echo "error: start needs root (slurmd runs jobs as their users): run it with sudo" >&2
    exit 1
  fi
  install_if_missing
  PATH=$PATH:/usr/sbin:/sbin
  mkdir -p "$dir" "$dir/munge" "$dir/state" "$dir/spool" "$dir/run" "$dir/log"
  # munged wants its key private, and its socket's folder open to all (clients of any user).
  chmod 700 "$dir/munge"
  chmod 755 "$dir" "$dir/run"

  if running_pid munged >/dev/null && running_pid slurmctld >/dev/null && running_pid slurmd >/dev/null; then
    echo "Slurm is already running from $dir"
  else
    if ! running_pid slurmctld >/dev/null && ! running_pid slurmd >/dev/null; then
      for p in "$port" $((port + 1)); do
        port_in_use "$p" && fail "port $p is taken by another program (a system Slurm?); set SLURM_LOCAL_PORT to another base port"
      done
      write_conf
    fi
    if ! running_pid munged >/dev/null; then
      start_munged
      wait_for_pid munged
    fi
    if ! running_pid slurmctld >/dev/null; then
      slurmctld -c -f "$conf" || fail "slurmctld did not start"
      wait_for_pid slurmctld
    fi
    if ! running_pid slurmd >/dev/null; then
      slurmd -f "$conf" -N "$node" || fail "slurmd did not start"
      wait_for_pid slurmd
    fi
  fi

  local state="" deadline=$((SECONDS + timeout))
  while [ $SECONDS -lt $deadline ]; do
    state=$(node_state)
    case $state in
      idle | mix | alloc) break ;;
    esac
    sleep 0.2
  done
  case $state in
    idle | mix | alloc) ;;
    *)
      sinfo -R >&2 2>/dev/null || true
      fail "node $node is not idle after ${timeout}s (sinfo says '${state:-nothing}')" ;;
  esac
  sinfo
  echo "Slurm is up. For sbatch, squeue and the other commands, run:"
  echo "export SLURM_CONF=$conf"
}

# slurmd first, so that it does not report to a slurmctld that is gone, and munged last.
cmd_stop() {
  local name pid deadline
  for name in slurmd slurmctld munged; do
    if pid=$(running_pid "$name"); then
      echo "stopping $name (pid $pid)"
      kill -TERM "$pid" 2>/dev/null || true
      deadline=$((SECONDS + 10))
      while [ -d "/proc/$pid" ] && [ $SECONDS -lt $deadline ]; do sleep 0.1; done
      if [ -d "/proc/$pid" ]; then
        echo "$name (pid $pid) did not stop in 10s: killing it"
        kill -KILL "$pid" 2>/dev/null || true
        while [ -d "/proc/$pid" ]; do sleep 0.1; done
      fi
    else
      echo "$name is not running"
    fi
  done
  rm -f "$socket"
}

cmd_status() {
  local name pid up=0
  PATH=$PATH:/usr/sbin:/sbin
  for name in munged slurmctld slurmd; do
    if pid=$(running_pid "$name"); then
      echo "$name: running (pid $pid)"
      up=$((up + 1))
    else
      echo "$name: not running"
    fi
  done
  echo "SLURM_CONF=$conf"
  if running_pid slurmctld >/dev/null && command -v sinfo >/dev/null 2>&1; then
    sinfo || true
  fi
  [ $up -eq 3 ]
}

case $1 in
  start) cmd_start ;;
  stop) cmd_stop ;;
  status) cmd_status ;;
  *) usage ;;
esac
