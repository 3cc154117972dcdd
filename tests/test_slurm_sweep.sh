#!/usr/bin/env bash
# The scripts of `maorl sweep --emit slurm` on a real Slurm: a one-node cluster started by
# scripts/slurm-local.sh in a temporary folder (docs/scaling.md, "Tested on a real Slurm").
#
#   tests/test_slurm_sweep.sh MAORL_BINARY SOURCE_DIR
#
# 1. A grid of 6 runs (v1; offline, online; seeds 0-2; 120 episodes, a snapshot every 5000 steps)
#    is emitted with --emit slurm and submitted with submit.sh --time=1 (one minute, Slurm's
#    shortest limit), while the same grid runs under the local `maorl sweep` as the reference.
# 2. Two faults on the scheduler: array task 3 is cancelled with scancel while it runs, and task 0
#    is killed by its time limit. Each is frozen (SIGSTOP of its maorl process) right after its
#    first snapshot, so that the interruption falls mid-run on any machine: the runs take a few
#    seconds, the limit fires after 60-90 s. The other four tasks complete, and the aggregation
#    job, which waits with afterok, is left pending with DependencyNeverSatisfied.
# 3. submit.sh again (no limit): the four finished tasks exit at once without touching their runs,
#    the two interrupted ones resume from their latest snapshot, the aggregation job writes
#    table.csv, and every run's state_hash equals the local sweep's.
#
# Final job states come from jobcomp/filetxt (no slurmdbd here, so no sacct; see slurm-local.sh).
# Exit status: 0 passed, 1 failed, 77 skipped (CTest SKIP_RETURN_CODE) when Slurm cannot be set up
# on this machine; with MAORL_SLURM_REQUIRED=1 that is a failure instead.
set -euo pipefail

if [ $# -ne 2 ]; then
  echo "usage: $0 MAORL_BINARY SOURCE_DIR" >&2
  exit 2
fi
MAORL=$(cd "$(dirname "$1")" && pwd -P)/$(basename "$1")
SOURCE_DIR=$(cd "$2" && pwd -P)
SLURM_LOCAL="$SOURCE_DIR/scripts/slurm-local.sh"
WORK=$(mktemp -d /tmp/maorl_slurm_XXXXXX)
CLUSTER="$WORK/cluster"
OUT="$WORK/slurm"
LOCAL="$WORK/local"
GRID=(--envs v1 --agents offline,online --seeds 0-2 --episodes 120 --snapshot-every 5000)
# Task order is the local sweep's: envs x agents x seeds.
RUNS=(v1-offline-seed0 v1-offline-seed1 v1-offline-seed2 v1-online-seed0 v1-online-seed1 v1-online-seed2)
TIMEOUT_TASK=0
CANCEL_TASK=3
START=$SECONDS
LOCAL_PID=""
FROZEN_DIRS=()

note() { echo "[slurm-test $((SECONDS - START))s] $*"; }

dump() {
  local file
  for file in "$CLUSTER"/log/slurmctld.log "$CLUSTER"/log/slurmd.log "$CLUSTER"/log/jobcomp.txt "$OUT"/slurm/*.out \
              "$OUT"/runs/*/log.txt "$LOCAL.log"; do
    [ -s "$file" ] || continue
    echo "--- $file (last 20 lines)"
    tail -n 20 "$file"
  done
}

fail() {
  echo "FAIL: $*"
  dump
  exit 1
}

# The local sweep runs in its own session (setsid below), so its runs can be stopped as one process
# group: SIGTERM first (the sweep passes it on), SIGKILL for whatever is left after 10 s. A plain
# `wait` could hang for ever on a run that is stopped.
stop_local_sweep() {
  local deadline=$((SECONDS + 10))
  kill -TERM -- "-$LOCAL_PID" 2>/dev/null || true
  kill -CONT -- "-$LOCAL_PID" 2>/dev/null || true
  while kill -0 -- "-$LOCAL_PID" 2>/dev/null && [ $SECONDS -lt $deadline ]; do sleep 0.1; done
  kill -KILL -- "-$LOCAL_PID" 2>/dev/null || true
  wait "$LOCAL_PID" 2>/dev/null || true
  LOCAL_PID=""
}

cleanup() {
  local status=$? pid dir
  # A frozen task's maorl would otherwise outlive the test, stopped. It is looked up again by its
  # run folder, so a recycled pid is never hit; SIGKILL needs no SIGCONT.
  for dir in "${FROZEN_DIRS[@]}"; do
    pid=$(task_maorl_pid "$dir")
    if [ -n "$pid" ]; then kill -KILL "$pid" 2>/dev/null || true; fi
  done
  if [ -n "$LOCAL_PID" ]; then stop_local_sweep; fi
  timeout 60 bash "$SLURM_LOCAL" stop "$CLUSTER" || true
  if [ "${MAORL_SLURM_KEEP:-0}" = 1 ]; then echo "kept $WORK"; else rm -rf "$WORK"; fi
  exit "$status"
}
trap cleanup EXIT
trap 'exit 1' INT TERM HUP

# --- the cluster -------------------------------------------------------------------------------
start_status=0
env_line=$(bash "$SLURM_LOCAL" start "$CLUSTER" --owner $$ 2>"$WORK/start.err") || start_status=$?
if [ "$start_status" -eq 3 ]; then
  if [ "${MAORL_SLURM_REQUIRED:-0}" = 1 ]; then fail "Slurm cannot start: $(cat "$WORK/start.err")"; fi
  echo "SKIPPED: a local Slurm cannot start on this machine, so the emitted job array was not run:"
  sed 's/^/  /' "$WORK/start.err"
  exit 77
fi
[ "$start_status" -eq 0 ] || fail "slurm-local.sh start exited with $start_status: $(cat "$WORK/start.err")"
eval "$env_line"
note "cluster up: $(tail -n 1 "$WORK/start.err")"

# Slurm client calls: each bounded, so a dead controller fails the test instead of hanging it.
sq() { timeout 20 squeue "$@"; }

# The reference: the same grid under the local sweep, at the same time as the cluster works.
setsid "$MAORL" sweep "${GRID[@]}" --jobs 1 --out "$LOCAL" >"$LOCAL.log" 2>&1 &
LOCAL_PID=$!

# --jobs 2 emits the throttle (--array=0-5%2), which sbatch has to accept; the node has 2 CPUs
# here anyway.
"$MAORL" sweep "${GRID[@]}" --jobs 2 --out "$OUT" --emit slurm >"$WORK/emit.txt" 2>&1 || fail "--emit slurm: $(cat "$WORK/emit.txt")"
grep -qx 'runs=6' "$WORK/emit.txt" || fail "--emit slurm did not write 6 runs: $(cat "$WORK/emit.txt")"

# submit.sh prints "submitted run array A (6 tasks) and aggregation job B (...)".
submit() {
  local text
  text=$(timeout 60 bash "$OUT/submit.sh" "$@" 2>&1) || fail "submit.sh $*: $text"
  [[ "$text" =~ submitted\ run\ array\ ([0-9]+)\ \(6\ tasks\)\ and\ aggregation\ job\ ([0-9]+) ]] ||
    fail "unexpected submit.sh output: $text"
  ARRAY=${BASH_REMATCH[1]}
  AGGREGATE=${BASH_REMATCH[2]}
}

# The final state of array task ARRAY_TASK of ARRAY_JOB from the jobcomp file, or nothing yet.
task_state() {
  grep -s " ArrayJobId=$1 ArrayTaskId=$2 " "$CLUSTER/log/jobcomp.txt" | tail -n 1 | sed -n 's/.* JobState=\([A-Z_]*\) .*/\1/p'
}
job_state() {
  grep -s "^JobId=$1 " "$CLUSTER/log/jobcomp.txt" | tail -n 1 | sed -n 's/.* JobState=\([A-Z_]*\) .*/\1/p'
}

# wait_for SECONDS WHAT COMMAND...: polls COMMAND until it succeeds.
wait_for() {
  local seconds=$1 what=$2 deadline=$((SECONDS + $1))
  shift 2
  until "$@"; do
    [ $SECONDS -lt $deadline ] || fail "timed out after ${seconds}s waiting for $what"
    sleep 0.2
  done
}

all_tasks_ended() {
  local task
  for task in 0 1 2 3 4 5; do [ -n "$(task_state "$1" "$task")" ] || return 1; done
}

# The maorl process of a running array task: the one whose command line has `--out DIR` with the
# task's own run folder, which no other process has (the local sweep writes under $LOCAL). An
# earlier version asked `scontrol listpids`; under proctrack/linuxproc that once named a process
# of the local sweep, which was then frozen instead of the task (CI, 2026-12-16).
task_maorl_pid() {
  local dir=$1 proc pid k comm
  local -a args
  # /proc directly rather than pgrep: procps is not among the README's packages.
  for proc in /proc/[0-9]*; do
    pid=${proc#/proc/}
    read -r comm 2>/dev/null <"$proc/comm" || continue
    [ "$comm" = maorl ] || continue
    mapfile -d '' args 2>/dev/null <"$proc/cmdline" || continue
    for ((k = 0; k + 1 < ${#args[@]}; k++)); do
      if [ "${args[k]}" = --out ] && [ "${args[k + 1]}" = "$dir" ]; then echo "$pid"; return 0; fi
    done
  done
}

has_snapshot() { compgen -G "$1/snapshots/step_????????????.snap" >/dev/null; }

# freeze_after_first_snapshot TASK: lets the task's run go in 20 ms slices until its first
# snapshot exists, then leaves it stopped. A slice is far shorter than the run, so the run is
# stopped mid-way whatever the machine's speed.
freeze_after_first_snapshot() {
  local task=$1 dir="$OUT/runs/${RUNS[$1]}" pid="" deadline=$((SECONDS + 90))
  while [ -z "$pid" ]; do
    [ $SECONDS -lt $deadline ] || fail "array task $task never ran maorl"
    pid=$(task_maorl_pid "$dir")
    [ -n "$pid" ] || sleep 0.05
  done
  kill -STOP "$pid"
  FROZEN_DIRS+=("$dir")
  until has_snapshot "$dir"; do
    [ ! -f "$dir/summary.json" ] || fail "array task $task finished before it could be interrupted"
    [ $SECONDS -lt $deadline ] || fail "array task $task wrote no snapshot"
    kill -CONT "$pid"
    sleep 0.02
    kill -STOP "$pid" 2>/dev/null || fail "array task $task's maorl exited before its first snapshot"
  done
  [ ! -f "$dir/summary.json" ] || fail "array task $task finished before it could be interrupted"
  FROZEN_AT[$task]=$(ls "$dir/snapshots" | tail -n 1)
  note "array task $task (${RUNS[$task]}) stopped mid-run after ${FROZEN_AT[$task]}"
}

declare -A FROZEN_AT

# --- first submission: two faults ----------------------------------------------------------------
submit --time=1
FIRST_ARRAY=$ARRAY
FIRST_AGGREGATE=$AGGREGATE
note "submitted array $ARRAY with --time=1, aggregation job $AGGREGATE"
job_text=$(timeout 20 scontrol show job "$ARRAY" 2>&1) || fail "scontrol show job $ARRAY: $job_text"
[[ "$job_text" == *"ArrayTaskThrottle=2"* ]] || fail "the array's throttle %2 did not reach Slurm: $job_text"
[[ "$job_text" == *"TimeLimit=00:01:00"* ]] || fail "submit.sh did not pass --time=1 to sbatch: $job_text"

freeze_after_first_snapshot "$TIMEOUT_TASK"
freeze_after_first_snapshot "$CANCEL_TASK"
[ "$(sq -h -j "${ARRAY}_$CANCEL_TASK" -o '%T')" = RUNNING ] || fail "array task $CANCEL_TASK is not running before scancel"
timeout 20 scancel "${ARRAY}_$CANCEL_TASK" || fail "scancel ${ARRAY}_$CANCEL_TASK failed"
note "scancel ${ARRAY}_$CANCEL_TASK; waiting for the time limit of task $TIMEOUT_TASK (60-90 s)"

wait_for 150 "the first array's tasks to end" all_tasks_ended "$ARRAY"
for task in 0 1 2 3 4 5; do
  state=$(task_state "$ARRAY" "$task")
  case $task in
    "$TIMEOUT_TASK") expected=TIMEOUT ;;
    "$CANCEL_TASK") expected=CANCELLED ;;
    *) expected=COMPLETED ;;
  esac
  [ "$state" = "$expected" ] || fail "array task $task ended $state, expected $expected"
done
note "first array: task $TIMEOUT_TASK TIMEOUT, task $CANCEL_TASK CANCELLED, the other four COMPLETED"

# afterok cannot be met any more: Slurm keeps the aggregation job pending, as docs/scaling.md says.
# The controller re-evaluates dependencies on its next scheduling pass, so this may take a moment.
never_satisfied() { [ "$(sq -h -j "$AGGREGATE" -o '%T %r')" = "PENDING DependencyNeverSatisfied" ]; }
wait_for 60 "the aggregation job $AGGREGATE to be PENDING with DependencyNeverSatisfied" never_satisfied
timeout 20 scancel "$AGGREGATE" || fail "scancel $AGGREGATE failed"
[ ! -e "$OUT/table.csv" ] || fail "table.csv was written although two tasks failed"

for task in "$TIMEOUT_TASK" "$CANCEL_TASK"; do
  dir="$OUT/runs/${RUNS[$task]}"
  [ ! -e "$dir/summary.json" ] || fail "${RUNS[$task]} has a summary after being interrupted"
  [ -f "$dir/metrics.csv" ] && has_snapshot "$dir" || fail "${RUNS[$task]} has no metrics.csv or no snapshot"
done
declare -A BEFORE
for task in 1 2 4 5; do
  BEFORE[$task]=$(cat "$OUT/runs/${RUNS[$task]}/summary.json" "$OUT/runs/${RUNS[$task]}/log.txt" | md5sum)
done

# --- resubmission ----------------------------------------------------------------------------------
submit
note "resubmitted: array $ARRAY, aggregation job $AGGREGATE"
wait_for 120 "the second array's tasks to end" all_tasks_ended "$ARRAY"
aggregate_done() { [ -n "$(job_state "$AGGREGATE")" ]; }
wait_for 60 "the aggregation job $AGGREGATE to end" aggregate_done
for task in 0 1 2 3 4 5; do
  state=$(task_state "$ARRAY" "$task")
  [ "$state" = COMPLETED ] || fail "resubmitted array task $task ended $state"
done
[ "$(job_state "$AGGREGATE")" = COMPLETED ] || fail "aggregation job ended $(job_state "$AGGREGATE")"
note "second array and aggregation job COMPLETED"

for task in 0 1 2 3 4 5; do
  text=$(cat "$OUT/slurm/run-${ARRAY}_$task.out")
  if [ "$task" = "$TIMEOUT_TASK" ] || [ "$task" = "$CANCEL_TASK" ]; then
    [[ "$text" == *"resuming $OUT/runs/${RUNS[$task]} from $OUT/runs/${RUNS[$task]}/snapshots/step_"* ]] ||
      fail "task $task did not resume from a snapshot: $text"
  else
    [[ "$text" == *"$OUT/runs/${RUNS[$task]} already finished"* ]] || fail "task $task was rerun: $text"
    after=$(cat "$OUT/runs/${RUNS[$task]}/summary.json" "$OUT/runs/${RUNS[$task]}/log.txt" | md5sum)
    [ "$after" = "${BEFORE[$task]}" ] || fail "the finished run ${RUNS[$task]} changed on resubmission"
  fi
done

[ -f "$OUT/table.csv" ] || fail "the aggregation job wrote no table.csv"
for agent in online offline; do
  grep -q "^v1,$agent,3," "$OUT/table.csv" || fail "table.csv has no row v1,$agent with 3 seeds: $(cat "$OUT/table.csv")"
done

# --- the hashes against the local sweep ----------------------------------------------------------
local_status=0
wait "$LOCAL_PID" || local_status=$?
LOCAL_PID=""
[ "$local_status" -eq 0 ] || fail "the local sweep exited with $local_status"
state_hash() { sed -n 's/.*"state_hash": *"\([^"]*\)".*/\1/p' "$1/summary.json"; }
for run in "${RUNS[@]}"; do
  slurm_hash=$(state_hash "$OUT/runs/$run")
  local_hash=$(state_hash "$LOCAL/runs/$run")
  [ -n "$slurm_hash" ] || fail "$run: no state_hash in the Slurm run's summary.json"
  [ "$slurm_hash" = "$local_hash" ] || fail "$run: state_hash $slurm_hash on Slurm, $local_hash locally"
  # The task's Slurm output reports the same hash.
  for task in 0 1 2 3 4 5; do [ "${RUNS[$task]}" = "$run" ] && break; done
  grep -qF "$OUT/runs/$run" "$OUT/slurm/run-${ARRAY}_$task.out" &&
    grep -qF ", state_hash=$local_hash" "$OUT/slurm/run-${ARRAY}_$task.out" ||
    fail "$run: the output of array task ${ARRAY}_$task does not report state_hash=$local_hash"
  echo "  $run: $slurm_hash (Slurm) = $local_hash (local)"
done
for task in "$TIMEOUT_TASK" "$CANCEL_TASK"; do
  steps=$(sed -n 's/.*"steps": *\([0-9]*\).*/\1/p' "$OUT/runs/${RUNS[$task]}/summary.json")
  echo "  ${RUNS[$task]} was interrupted after ${FROZEN_AT[$task]} of $steps steps"
done
note "PASSED: arrays $FIRST_ARRAY (aggregation $FIRST_AGGREGATE cancelled) and $ARRAY (aggregation $AGGREGATE)"
