#!/usr/bin/env bash
# A single-node Slurm cluster (munged, slurmctld, slurmd on 127.0.0.1) that lives entirely in one
# folder: its configuration, munge key, sockets, state, spool, logs and pid files. Nothing outside
# that folder is read or written apart from the Debian packages, which `start` installs when they
# are missing (slurm-wlm and munge, without recommends). Used by tests/test_slurm_sweep.sh to run
# the scripts of `maorl sweep --emit slurm` on a real scheduler; see docs/scaling.md.
#
#   scripts/slurm-local.sh start DIR [--owner PID]
#       DIR must not exist or be empty. Prints `export SLURM_CONF=DIR/etc/slurm.conf` on stdout when
#       the node is idle. A watchdog stops the cluster when the owner process (default: the caller)
#       exits, or after MAORL_SLURM_MAX_SECONDS (default 1800), whichever comes first, so a test that
#       is killed cannot leave daemons behind for long.
#   scripts/slurm-local.sh stop DIR
#       Cancels the jobs, stops the daemons and every process still running with DIR's SLURM_CONF
#       (job steps, the jobs' own processes), all by pid. Safe to call twice.
#
# Exit status of start: 0 ready; 3 Slurm cannot run on this machine (packages missing and not
# installable, or a daemon does not come up: the reason and the log tail go to stderr); 2 usage.
# The ports are picked free at start (never Slurm's default 6817/6818), so a leftover cluster of an
# earlier run never collides with a new one, and every client call has a timeout.
set -euo pipefail

usage() {
  echo "usage: $0 start DIR [--owner PID] | stop DIR" >&2
  exit 2
}

log() { echo "slurm-local: $*" >&2; }

need_packages() {
  local tool
  for tool in munged mungekey slurmctld slurmd sbatch sinfo squeue scancel scontrol; do
    command -v "$tool" >/dev/null 2>&1 || PATH="$PATH:/usr/sbin:/sbin" command -v "$tool" >/dev/null 2>&1 || return 0
  done
  return 1
}

install_packages() {
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    if sudo -n true 2>/dev/null; then sudo="sudo -n"; else
      log "slurm-wlm and munge are not installed and this user cannot install them (not root, no sudo)"
      return 1
    fi
  fi
  log "installing slurm-wlm and munge (Debian packages, no recommends)"
  # The packages' own services are not wanted: the cluster below runs from DIR. Debian's
  # policy-rc.d (present in containers) already keeps them from starting; where it is absent the
  # services fail for want of /etc/slurm/slurm.conf, which is harmless.
  if ! timeout 600 $sudo apt-get update -qq >/dev/null 2>&1 ||
     ! DEBIAN_FRONTEND=noninteractive timeout 900 $sudo apt-get install -y -qq --no-install-recommends \
       slurm-wlm munge >/dev/null 2>&1; then
    log "apt-get could not install slurm-wlm and munge"
    return 1
  fi
}

# A TCP port is taken if any socket of /proc/net/tcp{,6} has it as its local port.
port_taken() {
  local hex
  hex=$(printf '%04X' "$1")
  grep -qE "^ *[0-9]+: [0-9A-F]+:$hex " /proc/net/tcp /proc/net/tcp6 2>/dev/null
}

# Pids of processes started with this cluster's SLURM_CONF in their environment: the daemons,
# slurmstepd (it inherits slurmd's environment) and the jobs (sbatch exports the submitter's).
cluster_pids() {
  local dir=$1 file pid
  { grep -lzxF -- "SLURM_CONF=$dir/etc/slurm.conf" /proc/[0-9]*/environ 2>/dev/null || true; } | while read -r file; do
    pid=${file#/proc/}
    pid=${pid%/environ}
    # Not this script, nor its caller (a test that exported SLURM_CONF and calls stop from its trap).
    if [ "$pid" != "$$" ] && [ "$pid" != "$PPID" ] && [ "$pid" != "$BASHPID" ]; then echo "$pid"; fi
  done
}

# A process that has exited but is not reaped yet (its parent, often pid 1 in a container, reaps
# when it gets to it) still answers kill -0: such a zombie counts as gone.
is_running() {
  local stat
  { read -r stat <"/proc/$1/stat"; } 2>/dev/null || return 1
  stat=${stat##*) }
  [ "${stat%% *}" != Z ]
}

kill_and_wait() {
  # kill_and_wait SECONDS PID...: TERM, then KILL whatever is left after SECONDS.
  local seconds=$1 pid deadline alive
  shift
  [ $# -gt 0 ] || return 0
  kill -TERM "$@" 2>/dev/null || true
  deadline=$((SECONDS + seconds))
  while :; do
    alive=()
    for pid in "$@"; do is_running "$pid" && alive+=("$pid"); done
    [ ${#alive[@]} -eq 0 ] && return 0
    if [ $SECONDS -ge $deadline ]; then
      kill -KILL "${alive[@]}" 2>/dev/null || true
      return 0
    fi
    sleep 0.2
  done
}

do_stop() {
  local dir=$1 pid pids
  [ -f "$dir/etc/slurm.conf" ] || return 0
  if [ -f "$dir/run/slurmctld.pid" ] && is_running "$(cat "$dir/run/slurmctld.pid")"; then
    SLURM_CONF="$dir/etc/slurm.conf" timeout 10 scancel --full --quiet --user="$(id -un)" >/dev/null 2>&1 || true
  fi
  # The watchdog (so that it does not race this stop) and the daemons, all at once; a pid file
  # counts only if its process is still one of this cluster's (a pid may have been reused since).
  local ours
  ours=" $(cluster_pids "$dir" | tr '\n' ' ') "
  pids=()
  for name in watchdog slurmd slurmctld munged; do
    if [ -f "$dir/run/$name.pid" ]; then
      pid=$(cat "$dir/run/$name.pid")
      if [[ "$ours" == *" $pid "* ]]; then pids+=("$pid"); fi
    fi
  done
  kill_and_wait 10 "${pids[@]}"
  rm -f "$dir"/run/*.pid
  # Whatever is left of the jobs: their slurmstepd and the processes they started.
  mapfile -t pids < <(cluster_pids "$dir")
  kill_and_wait 5 "${pids[@]}"
}

show_log_tail() {
  local file
  for file in "$@"; do
    [ -s "$file" ] || continue
    echo "--- last lines of $file" >&2
    tail -n 15 "$file" >&2
  done
}

do_start() {
  local dir=$1 owner=$2
  if [ -e "$dir" ] && [ -n "$(ls -A "$dir" 2>/dev/null)" ]; then
    log "$dir exists and is not empty: start needs a fresh folder"
    return 2
  fi
  export PATH="$PATH:/usr/sbin:/sbin"
  if need_packages; then install_packages || return 3; fi
  mkdir -p "$dir"
  dir=$(cd "$dir" && pwd -P)
  mkdir -p "$dir"/{etc,munge,state,spool,log,run,tmp}
  chmod 0700 "$dir/munge"
  local user host conf
  user=$(id -un)
  host=$(hostname -s)
  conf="$dir/etc/slurm.conf"

  # munge: a fresh key only this cluster uses, its socket, seed, pid and log all in DIR.
  if ! mungekey --create --keyfile="$dir/munge/munge.key" --bits=1024 >/dev/null 2>&1; then
    dd if=/dev/urandom of="$dir/munge/munge.key" bs=128 count=1 status=none
  fi
  chmod 0400 "$dir/munge/munge.key"
  local munge_args=(--foreground --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket"
                    --pid-file="$dir/run/munged.pid.own" --log-file="$dir/log/munged.log"
                    --seed-file="$dir/munge/munged.seed" --num-threads=2)
  SLURM_CONF="$conf" setsid munged "${munge_args[@]}" </dev/null >>"$dir/log/munged.out" 2>&1 &
  echo $! >"$dir/run/munged.pid"
  local i
  for i in $(seq 1 50); do
    if [ -S "$dir/munge/munge.socket" ] && timeout 5 munge -S "$dir/munge/munge.socket" -n 2>/dev/null |
         timeout 5 unmunge -S "$dir/munge/munge.socket" >/dev/null 2>&1; then break; fi
    if ! is_running "$(cat "$dir/run/munged.pid")" || [ "$i" -eq 50 ]; then
      log "munged did not start"
      show_log_tail "$dir/log/munged.out" "$dir/log/munged.log"
      do_stop "$dir"
      return 3
    fi
    sleep 0.2
  done

  # Two free ports in a range far from Slurm's defaults, starting at a place that depends on our
  # pid so that concurrent clusters rarely probe the same ports.
  local ctld_port="" slurmd_port="" p
  for i in $(seq 0 199); do
    p=$((21000 + (($$ + i * 7) % 200) * 2))
    if ! port_taken "$p" && ! port_taken $((p + 1)); then ctld_port=$p; slurmd_port=$((p + 1)); break; fi
  done
  if [ -z "$ctld_port" ]; then
    log "no free pair of ports in 21000-21399"
    do_stop "$dir"
    return 3
  fi

  # The node as slurmd sees it (CPUs, sockets, cores, threads, memory): `slurmd -C` prints the line.
  local hardware
  hardware=$(slurmd -C 2>/dev/null | sed -n 's/^NodeName=[^ ]* //p' | head -n 1)
  if [ -z "$hardware" ]; then hardware="CPUs=$(nproc)"; fi
  : >"$dir/etc/plugstack.conf"
  cat >"$conf" <<EOF
# Written by scripts/slurm-local.sh: one node on 127.0.0.1, everything under $dir.
ClusterName=maorl-local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge/munge.socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid.own
SlurmdPidFile=$dir/run/slurmd.pid.own
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
TmpFS=$dir/tmp
PlugStackConfig=$dir/etc/plugstack.conf
MailProg=/bin/true
# No cgroups (containers rarely delegate them): processes are tracked through /proc.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
# No slurmdbd: every finished job (array tasks one line each) goes to a text file instead, which
# is what tests/test_slurm_sweep.sh reads for the final states (COMPLETED, CANCELLED, TIMEOUT).
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/log/jobcomp.txt
# Cores are the consumable resource, so one node runs as many one-CPU tasks as it has cores.
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/builtin
MpiDefault=none
ReturnToService=2
MessageTimeout=5
SlurmctldTimeout=30
SlurmdTimeout=30
# A job past its time limit or cancelled gets SIGTERM, then SIGKILL this many seconds later.
KillWait=2
InactiveLimit=0
MinJobAge=600
NodeName=$host NodeAddr=127.0.0.1 $hardware State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

  SLURM_CONF="$conf" setsid slurmctld -D -i -f "$conf" </dev/null >>"$dir/log/slurmctld.out" 2>&1 &
  echo $! >"$dir/run/slurmctld.pid"
  SLURM_CONF="$conf" setsid slurmd -D -N "$host" -f "$conf" </dev/null >>"$dir/log/slurmd.out" 2>&1 &
  echo $! >"$dir/run/slurmd.pid"

  # The watchdog: stops the cluster when the owner is gone or the lifetime is over.
  SLURM_CONF="$conf" setsid bash "$0" watchdog "$dir" "$owner" </dev/null >>"$dir/log/watchdog.out" 2>&1 &
  echo $! >"$dir/run/watchdog.pid"

  local state=""
  for i in $(seq 1 150); do
    state=$(SLURM_CONF="$conf" timeout 10 sinfo -h -N -n "$host" -o '%t' 2>/dev/null | head -n 1 || true)
    [ "$state" = "idle" ] && break
    if ! is_running "$(cat "$dir/run/slurmctld.pid")" || ! is_running "$(cat "$dir/run/slurmd.pid")" ||
       [ "$i" -eq 150 ]; then
      log "the node did not become idle (last sinfo state: '${state:-none}')"
      show_log_tail "$dir/log/slurmctld.out" "$dir/log/slurmctld.log" "$dir/log/slurmd.out" "$dir/log/slurmd.log"
      do_stop "$dir"
      return 3
    fi
    sleep 0.2
  done
  log "node $host idle (ports $ctld_port/$slurmd_port, $hardware)"
  echo "export SLURM_CONF=$conf"
}

[ $# -ge 2 ] || usage
command=$1
dir=$2
shift 2
case "$command" in
  start)
    owner=$PPID
    while [ $# -gt 0 ]; do
      case "$1" in
        --owner) [ $# -ge 2 ] || usage; owner=$2; shift 2 ;;
        *) usage ;;
      esac
    done
    do_start "$dir" "$owner"
    ;;
  watchdog)
    [ $# -eq 1 ] || usage
    end=$((SECONDS + ${MAORL_SLURM_MAX_SECONDS:-1800}))
    while is_running "$1" && [ $SECONDS -lt $end ]; do sleep 1; done
    do_stop "$dir"
    ;;
  stop)
    [ $# -eq 0 ] || usage
    [ -d "$dir" ] || exit 0
    do_stop "$(cd "$dir" && pwd -P)"
    ;;
  *) usage ;;
esac
