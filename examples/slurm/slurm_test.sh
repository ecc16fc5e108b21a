#!/bin/bash
# The heavy Slurm test (ctest -L heavy, docs/experiments.md "On a Slurm cluster"): starts a
# single-node Slurm on this machine, submits a sharded campaign with submit.sh, waits for the
# merge job, and checks that the merged table.md and flights.csv equal an unsharded run's byte
# for byte. Installs slurm-wlm and munge with apt-get when missing (needs root); every daemon
# runs from a fresh temporary folder (config, state, logs, munge key and socket) and is
# stopped on exit, failed or not.
#
#   examples/slurm/slurm_test.sh SIGHTLINE_CAMPAIGN [--keep]
set -euo pipefail

campaign=${1:?usage: slurm_test.sh SIGHTLINE_CAMPAIGN [--keep]}
keep=${2:-}
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
campaign=$(cd "$(dirname "$campaign")" && pwd)/$(basename "$campaign")
started=$(date +%s)
say() { echo "slurm_test: $*"; }
fail() { echo "slurm_test: FAILED: $*" >&2; exit 1; }

# ---- 1. the packages ----
need=()
for cmd in munged slurmctld slurmd sbatch; do command -v "$cmd" > /dev/null || need+=("$cmd"); done
if [ "${#need[@]}" -gt 0 ]; then
  [ "$(id -u)" -eq 0 ] || fail "missing ${need[*]}; run as root to install slurm-wlm and munge, or install them"
  say "installing slurm-wlm and munge (missing: ${need[*]})"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y --no-install-recommends slurm-wlm munge > /dev/null ||
    { apt-get update > /dev/null && apt-get install -y --no-install-recommends slurm-wlm munge > /dev/null; } ||
    fail "apt-get install slurm-wlm munge"
fi
# Debian's postinst may start the packaged daemons where an init system runs: ours use their own
# ports, socket and state, so they do not meet.

# ---- 2. a private single-node cluster ----
work=$(mktemp -d /tmp/sightline_slurm.XXXXXX)
chmod 755 "$work"
pids=()
# Processes of this cluster besides the daemons in pids: a job's slurmstepd (it outlives the
# job, and slurmd, to tidy up) and the job's own, known by the SLURM_CONF they inherited.
strays() {
  local e pid
  for e in $(grep -lzx "SLURM_CONF=$work/etc/slurm.conf" /proc/[0-9]*/environ 2> /dev/null); do
    pid=${e#/proc/}
    pid=${pid%/environ}
    [[ " $$ ${pids[*]} " == *" $pid "* ]] || echo "$pid"
  done
  return 0
}
cleanup() {
  local rc=$? pid
  if [ "${#pids[@]}" -gt 2 ]; then  # slurmctld runs: cancel what is left of this cluster's jobs
    scancel --user="$(id -un)" 2> /dev/null || true
    for _ in $(seq 50); do [ -z "$(squeue -h 2> /dev/null)" ] && break; sleep 0.2; done
  fi
  for _ in $(seq 50); do [ -z "$(strays)" ] && break; sleep 0.1; done
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do kill "${pids[i]}" 2> /dev/null || true; done
  for pid in $(strays); do kill "$pid" 2> /dev/null || true; done
  for _ in $(seq 50); do
    local alive=0
    for pid in "${pids[@]}"; do kill -0 "$pid" 2> /dev/null && alive=1; done
    [ "$alive" -eq 0 ] && [ -z "$(strays)" ] && break
    sleep 0.1
  done
  for pid in "${pids[@]}" $(strays); do kill -9 "$pid" 2> /dev/null || true; done
  if [ "$rc" -ne 0 ]; then
    for f in "$work"/log/*.log "$work"/out/slurm-*.out; do
      [ -f "$f" ] && { echo "---- $f (last 30 lines)"; tail -n 30 "$f"; }
    done
  fi
  if [ "$rc" -eq 0 ] && [ "$keep" != "--keep" ]; then rm -rf "$work"; else say "kept $work"; fi
  say "wall time $(($(date +%s) - started)) s"
}
trap cleanup EXIT
trap 'exit 130' INT TERM
mkdir -p "$work"/{etc,munge,log,run,state/ctld,state/d,out}
chmod 711 "$work/munge"  # the socket needs x for all; the key itself is 400

# munge: a fresh key and a private socket.
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$work/munge/munge.key"
socket=$work/munge/munge.socket
munged --foreground --force --key-file="$work/munge/munge.key" --socket="$socket" \
  --pid-file="$work/run/munged.pid" --seed-file="$work/munge/munge.seed" 2> "$work/log/munged.log" &
pids+=($!)
for _ in $(seq 50); do [ -S "$socket" ] && break; sleep 0.1; done
[ -S "$socket" ] || fail "munged did not start (log: $work/log/munged.log)"
munge --socket="$socket" -n | unmunge --socket="$socket" > /dev/null || fail "munge credential round trip"

# Two free TCP ports for slurmctld and slurmd.
read -r ctld_port d_port < <(/usr/bin/python3 -c '
import socket
s = [socket.socket() for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*(x.getsockname()[1] for x in s))')

host=$(hostname -s)
node=$(slurmd -C | head -n 1)  # "NodeName=host CPUs=2 Boards=1 ... RealMemory=7957"
[[ "$node" == NodeName=* ]] || fail "slurmd -C printed '$node'"
export SLURM_CONF=$work/etc/slurm.conf
cat > "$SLURM_CONF" << CONF
# A single-node cluster for the test, without cgroups (a container has none to give).
ClusterName=sightline
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
StateSaveLocation=$work/state/ctld
SlurmdSpoolDir=$work/state/d
SlurmctldPidFile=$work/run/slurmctld.pid
SlurmdPidFile=$work/run/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
ReturnToService=2
MinJobAge=600
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -D -i -f "$SLURM_CONF" > "$work/log/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" -N "$host" > "$work/log/slurmd.out" 2>&1 &
pids+=($!)
state=
for _ in $(seq 120); do
  state=$(sinfo -h -n "$host" -o %T 2> /dev/null || true)
  [ "$state" = idle ] && break
  sleep 0.5
done
[ "$state" = idle ] || fail "node $host is '$state', not idle, after 60 s"
say "cluster up: $node"

# ---- 3. the campaign, sharded through Slurm and whole ----
args=(--table 1 -n 4)  # 6 rows x 4 flights in 3 shards of 2, 1 and 1 flights a row
ids=$(SIGHTLINE_CAMPAIGN=$campaign SIGHTLINE_SBATCH_OPTIONS="--output=$work/out/slurm-%A_%a.out" \
  "$here/submit.sh" 3 "$work/out" "${args[@]}")
array=$(awk '$1 == "array" {print $2}' <<< "$ids")
merge=$(awk '$1 == "merge" {print $2}' <<< "$ids")
if [ -z "$array" ] || [ -z "$merge" ]; then fail "submit.sh printed '$ids'"; fi
say "submitted array $array and merge $merge"
"$campaign" "${args[@]}" -q -o "$work/whole" > /dev/null || fail "the unsharded run: $campaign ${args[*]}"

# The distinct states of a job (of an array: of its tasks), e.g. "COMPLETED ".
job_states() {
  scontrol -o show job "$1" 2> /dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2 | sort -u | tr '\n' ' '
}
deadline=$(($(date +%s) + 900))
while :; do
  s=$(job_states "$merge")
  case "$s" in
    "COMPLETED ") break ;;
    *FAILED* | *CANCELLED* | *TIMEOUT* | *NODE_FAIL* | *OUT_OF_MEMORY*)
      fail "merge job $merge is $s (array: $(job_states "$array"))" ;;
  esac
  [ "$(date +%s)" -lt "$deadline" ] || fail "merge job $merge still '$s' after 900 s"
  sleep 1
done
a=$(job_states "$array")
[ "$a" = "COMPLETED " ] || fail "array job $array: $a"
for f in table.md flights.csv; do
  cmp "$work/whole/$f" "$work/out/merged/$f" || fail "merged $f differs from the unsharded run's"
done
for k in 1 2 3; do [ -s "$work/out/shard_$k/flights.csv" ] || fail "no shard_$k/flights.csv"; done
say "ok: 3 shards merged by job $merge equal the unsharded table.md and flights.csv byte for byte"
