#!/usr/bin/env bash
# A sweep on a real Slurm (run by .ci/run): starts a one-node cluster on this machine
# (munged, slurmctld, slurmd; slurm.conf.in filled in, state in a temporary folder),
# plans a sweep of 2 values of eps* x 3 seeds, submits it with `granlog sweep slurm
# --submit`, and checks that
#   - every log is byte-identical to the same run made locally (`granlog sweep run`);
#   - a task killed mid-run (scancel --signal=KILL) is reported failed by `sweep status`,
#     and a second submission asks for that run alone and completes it, its log again
#     the local one;
#   - `granlog sweep stats` aggregates the replicas.
# The daemons are stopped at the end by their process ids. Without root (munged and
# slurmd need it here) or without the Slurm commands, it says SKIPPED and why.
#
#   tests/slurm/run.sh GRANLOG WORKDIR
set -euo pipefail
g=$(realpath "$1")
work=$(realpath "$2")
here=$(cd "$(dirname "$0")" && pwd)

skip() {
  echo "tests/slurm: SKIPPED: $*"
  exit 0
}
fail() {
  echo "tests/slurm: FAILED: $*" >&2
  for f in "$state"/*.log; do echo "--- $f" >&2; tail -n 20 "$f" >&2; done
  exit 1
}
[ "$(id -u)" = 0 ] || skip "not root: munged and slurmd cannot be started here"
for c in munged slurmctld slurmd sbatch squeue sinfo scancel; do
  command -v "$c" > /dev/null || skip "$c is not installed (apt-get install slurm-wlm munge)"
done

state=$(mktemp -d /tmp/granlog-slurm.XXXXXX)
chmod 700 "$state"
mkdir -p "$state/ctld" "$state/d"
pids=()
stop() {
  # This cluster's jobs first (no job step outlives the test), then by process id the
  # daemons we started and nothing else.
  if [ -n "${SLURM_CONF:-}" ]; then
    squeue -h -o %A 2> /dev/null | xargs -r scancel 2> /dev/null || true
    for _ in $(seq 50); do [ -z "$(squeue -h 2> /dev/null)" ] && break; sleep 0.2; done
  fi
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2> /dev/null || true; done
  rm -rf "$state"
}
trap stop EXIT

# munge: its key (Debian's, or a new one) and socket in the state folder.
if [ -r /etc/munge/munge.key ]; then
  cp /etc/munge/munge.key "$state/munge.key"
else
  mungekey --create --keyfile="$state/munge.key"
fi
chmod 600 "$state/munge.key"
munged --foreground --force --key-file="$state/munge.key" --socket="$state/munge.socket" \
  --pid-file="$state/munged.pid" --log-file="$state/munged.log" \
  --seed-file="$state/munged.seed" 2> "$state/munged.err.log" &
pids+=($!)

host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
port=$((20000 + RANDOM % 20000))
sed -e "s|@HOST@|$host|g" -e "s|@STATE@|$state|g" -e "s|@CPUS@|$cpus|g" -e "s|@MEM@|$mem|g" \
  -e "s|@CTLD_PORT@|$port|g" -e "s|@D_PORT@|$((port + 1))|g" \
  "$here/slurm.conf.in" > "$state/slurm.conf"
export SLURM_CONF="$state/slurm.conf"
for _ in $(seq 50); do [ -S "$state/munge.socket" ] && break; sleep 0.1; done
[ -S "$state/munge.socket" ] || fail "munged did not start"
slurmctld -D -i -f "$SLURM_CONF" > "$state/slurmctld.out.log" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" > "$state/slurmd.out.log" 2>&1 &
pids+=($!)
up=""
for _ in $(seq 120); do
  if sinfo -h -N -o %T 2> /dev/null | grep -q idle; then up=1; break; fi
  sleep 0.5
done
[ -n "$up" ] || fail "the node did not come up within 60 s"
echo "tests/slurm: a one-node cluster is up ($host, $cpus CPUs, Slurm $(sinfo -V | cut -d' ' -f2))"

# wait_for JOB SECONDS: until the job has left the queue.
wait_for() {
  for _ in $(seq $(($2 * 5))); do
    [ -z "$(squeue -h -j "$1" 2> /dev/null)" ] && return 0
    sleep 0.2
  done
  scancel "$1" || true
  fail "job $1 still queued or running after $2 s"
}

cd "$work"
rm -rf slurm-sweep local-sweep
cat > slurm-sweep.json << 'EOF'
{"base": {"n": 5000, "stop": {"until_cpp": 600}, "record": {"snapshot_every_cpp": 200}},
 "vary": {"restitution.eps_star": [0.6, 0.8]}, "replicas": 3, "seed": 21,
 "slurm": {"time": "00:10:00", "max_running": 2}}
EOF
"$g" sweep plan slurm-sweep.json --out slurm-sweep > /dev/null
"$g" sweep plan slurm-sweep.json --out local-sweep > /dev/null
"$g" sweep run local-sweep --quiet

job=$("$g" sweep slurm slurm-sweep --submit)
echo "tests/slurm: submitted job $job"
grep -q -- "--array=0-5%2" slurm-sweep/slurm/sweep.sbatch || fail "array: $(grep array slurm-sweep/slurm/sweep.sbatch)"
# Kill one task while it runs (as a node failure would).
victim=""
for _ in $(seq 300); do
  # (status exits 1 while the sweep is not complete)
  victim=$({ "$g" sweep status slurm-sweep --json || true; } | python3 -c '
import json, sys
runs = json.load(sys.stdin)["runs"]
print(next((r["index"] for r in runs if r["state"] == "running"), ""))')
  [ -n "$victim" ] && break
  sleep 0.1
done
[ -n "$victim" ] || fail "no run was seen running"
scancel --signal=KILL --full "${job}_${victim}"
echo "tests/slurm: killed task ${job}_${victim} mid-run"
wait_for "$job" 300
if "$g" sweep status slurm-sweep > status.txt; then fail "status says complete after a killed task"; fi
# (killed outright, or ended by the SIGTERM Slurm sends the job's other processes)
grep -Eq "^ +$victim +failed .*(killed|interrupted)" status.txt || fail "status: $(cat status.txt)"
grep -q "6 runs: 5 complete, 1 failed" status.txt || fail "status: $(cat status.txt)"

job2=$("$g" sweep slurm slurm-sweep --submit)
grep -q -- "--array=$victim%2" slurm-sweep/slurm/sweep.sbatch || fail "second array: $(grep array slurm-sweep/slurm/sweep.sbatch)"
echo "tests/slurm: resubmitted the missing run as job $job2"
wait_for "$job2" 300
"$g" sweep status slurm-sweep > status.txt || fail "status after the second job: $(cat status.txt)"
for f in local-sweep/logs/*.mcap; do
  cmp -s "$f" "slurm-sweep/logs/$(basename "$f")" || fail "$(basename "$f"): Slurm's log is not the local one"
done
"$g" sweep stats slurm-sweep > /dev/null
[ "$(wc -l < slurm-sweep/ensemble/temperature.csv)" -gt 10 ] || fail "no ensemble table"
ls slurm-sweep/slurm/"${job}"_*.out > /dev/null || fail "no per-task output files"
echo "tests/slurm: 6 runs on Slurm, byte-identical to the local ones; the killed one reported and completed by a second submission; aggregated"
