#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for trying the corpus-build job
# array (docs/slurm.md) and for tests/slurm_build_test.sh.
#
#   local_cluster.sh start DIR    munged + slurmctld + slurmd, everything under DIR
#   local_cluster.sh stop DIR     cancel the cluster's jobs, stop the daemons by pid file
#   local_cluster.sh status DIR   daemons, node state, queue
#   local_cluster.sh env DIR      prints `export SLURM_CONF=DIR/slurm.conf`
#
# DIR holds slurm.conf, a private munge key and socket, the controller state,
# the slurmd spool, pid files and logs, so the cluster never touches /etc/slurm,
# /etc/munge or a munged/slurmd already running on the machine. Clients find it
# through SLURM_CONF (`eval "$(local_cluster.sh env DIR)"`).
#
# Needs Debian's slurm-wlm and munge packages (`apt-get install -y slurm-wlm
# munge`); tested as root on Debian 12 (Slurm 22.05) in a sandbox without cgroups,
# hence proctrack/linuxproc and task/none. munged requires DIR and every folder
# above it to be searchable by all (o+x).
#
# Environment:
#   LOCAL_SLURM_PORT           slurmctld port (slurmd uses PORT+1); default: the
#                              first free pair from 16817 on
#   LOCAL_SLURM_START_TIMEOUT  seconds `start` waits for the node to be idle (30)
#   LOCAL_SLURM_CPUS           CPUs of the node (default: nproc)
#
# `start` fails (exit 1) with the reason and the daemon logs when the node is not
# idle in time, and then stops whatever it started. `stop` is idempotent.
set -euo pipefail

usage() {
  sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 1
}

[[ $# -eq 2 ]] || usage
action=$1
dir=$2

log() { echo "local_cluster: $*" >&2; }
die() {
  log "$*"
  exit 1
}

conf_of() { echo "$1/slurm.conf"; }

# Pid from a pid file, empty when the file is absent or the process is gone.
live_pid() {
  local file=$1 pid
  [[ -s $file ]] || return 0
  pid=$(tr -dc '0-9' <"$file")
  [[ -n $pid ]] && kill -0 "$pid" 2>/dev/null && echo "$pid"
  return 0
}

port_in_use() {
  local port=$1
  if command -v ss >/dev/null; then
    ss -Hltn "( sport = :$port )" 2>/dev/null | grep -q . && return 0
    return 1
  fi
  # Without ss: a port accepting connections is in use.
  (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null
}

pick_ports() {
  if [[ -n ${LOCAL_SLURM_PORT:-} ]]; then
    ctld_port=$LOCAL_SLURM_PORT
  else
    ctld_port=16817
    while port_in_use "$ctld_port" || port_in_use $((ctld_port + 1)); do
      ctld_port=$((ctld_port + 2))
      ((ctld_port < 16917)) || die "no free port pair in 16817..16917; set LOCAL_SLURM_PORT"
    done
  fi
  slurmd_port=$((ctld_port + 1))
  ! port_in_use "$ctld_port" || die "cannot start: port $ctld_port (slurmctld) is in use"
  ! port_in_use "$slurmd_port" || die "cannot start: port $slurmd_port (slurmd) is in use"
}

print_logs() {
  local d=$1 f
  for f in "$d/log/slurmctld.log" "$d/log/slurmd.log" "$d/munge/munged.log"; do
    [[ -f $f ]] || continue
    echo "----- last lines of $f" >&2
    tail -n 25 "$f" >&2
  done
}

write_conf() {
  local d=$1 node=$2 cpus=$3 user
  user=$(id -un)
  cat >"$(conf_of "$d")" <<EOF
# Written by tools/slurm/local_cluster.sh: a one-node cluster under $d.
ClusterName=panconvert-local
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$d/munge-socket/munge.socket
MpiDefault=none
# No cgroups in containers and sandboxes: track processes by parentage only.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
SlurmdParameters=config_overrides
# Cancel a job whose dependency can never be satisfied (e.g. the index step after
# a failed array task) instead of leaving it pending.
DependencyParameters=kill_invalid_depend
# Finished jobs stay visible to scontrol for 10 minutes.
MinJobAge=600
KillWait=5
InactiveLimit=0
SlurmdTimeout=120
MailProg=/bin/true
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc=$d/log/jobcomp.log
StateSaveLocation=$d/state
SlurmdSpoolDir=$d/spool
SlurmctldPidFile=$d/run/slurmctld.pid
SlurmdPidFile=$d/run/slurmd.pid
SlurmctldLogFile=$d/log/slurmctld.log
SlurmdLogFile=$d/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
}

# Processes other than this shell and its ancestors that hold a file or working
# directory inside DIR: job steps (slurmstepd writes to the slurmd log and spool)
# left behind by daemons that were killed.
processes_using() {
  local d=$1 p self_chain="" q
  q=$$
  while [[ -n $q && $q != 0 && $q != 1 ]]; do
    self_chain+=" $q "
    q=$(awk '/^PPid:/ {print $2}' "/proc/$q/status" 2>/dev/null || true)
  done
  # One find over every process's open files and working directory.
  for p in $(find /proc/[0-9]*/fd /proc/[0-9]*/cwd -maxdepth 1 \( -lname "$d/*" -o -lname "$d" \) \
    2>/dev/null | cut -d/ -f3 | sort -un); do
    [[ $self_chain == *" $p "* ]] || echo "$p"
  done
}

stop_pid() {
  local name=$1 pid=$2 i
  kill -TERM "$pid" 2>/dev/null || return 0
  for ((i = 0; i < 100; i++)); do
    kill -0 "$pid" 2>/dev/null || return 0
    sleep 0.1
  done
  log "$name (pid $pid) did not stop in 10 s; killing it"
  kill -KILL "$pid" 2>/dev/null || true
}

do_stop() {
  local d=$1 pid ctld jobs i leftovers munged_pid deadline alive=""
  [[ -d $d ]] || return 0
  d=$(cd "$d" && pwd)
  export SLURM_CONF
  SLURM_CONF=$(conf_of "$d")
  ctld=$(live_pid "$d/run/slurmctld.pid")
  if [[ -n $ctld && -f $SLURM_CONF ]]; then
    jobs=$(timeout 10 squeue -h -o %A 2>/dev/null | sort -u | tr '\n' ' ' || true)
    if [[ -n ${jobs// /} ]]; then
      log "cancelling jobs: $jobs"
      # shellcheck disable=SC2086
      timeout 10 scancel $jobs 2>/dev/null || true
      deadline=$((SECONDS + 15))
      while [[ -n $(timeout 5 squeue -h -o %A 2>/dev/null || true) ]] && ((SECONDS < deadline)); do
        sleep 0.5
      done
    fi
  fi
  pid=$(live_pid "$d/run/slurmd.pid")
  [[ -z $pid ]] || stop_pid slurmd "$pid"
  [[ -z $ctld ]] || stop_pid slurmctld "$ctld"
  # Job steps that outlived slurmd (linuxproc cannot reap them once it is gone).
  munged_pid=$(live_pid "$d/munge/munged.pid")
  leftovers=$(processes_using "$d" | grep -vx "${munged_pid:-none}" | tr '\n' ' ' || true)
  if [[ -n ${leftovers// /} ]]; then
    log "stopping processes still using $d: $leftovers"
    # shellcheck disable=SC2086
    kill -TERM $leftovers 2>/dev/null || true
    for ((i = 0; i < 50; i++)); do
      alive=""
      for pid in $leftovers; do kill -0 "$pid" 2>/dev/null && alive+="$pid "; done
      [[ -z $alive ]] && break
      sleep 0.1
    done
    if [[ -n $alive ]]; then
      log "killing $alive (still running 5 s after SIGTERM)"
      # shellcheck disable=SC2086
      kill -KILL $alive 2>/dev/null || true
    fi
  fi
  [[ -z $munged_pid ]] || stop_pid munged "$munged_pid"
  rm -f "$d/run/slurmctld.pid" "$d/run/slurmd.pid" "$d/munge/munged.pid"
  log "stopped (cluster in $d)"
}

# EXIT trap of `start`: a failed start leaves nothing running.
stop_after_failed_start() {
  local rc=$1
  trap - EXIT
  if [[ $rc -ne 0 ]]; then
    print_logs "$starting_dir"
    do_stop "$starting_dir"
  fi
  exit "$rc"
}

node_state() {
  timeout 10 sinfo -h -N -n "$1" -o %T 2>/dev/null | head -n 1 || true
}

do_start() {
  local d=$1 node cpus cmd timeout_s deadline state pid
  for cmd in munged munge unmunge slurmctld slurmd sinfo squeue scontrol sbatch; do
    command -v "$cmd" >/dev/null ||
      die "cannot start: '$cmd' not found; install Debian's slurm-wlm and munge (apt-get install -y slurm-wlm munge)"
  done
  mkdir -p "$d"
  d=$(cd "$d" && pwd)
  [[ -z $(live_pid "$d/run/slurmctld.pid") && -z $(live_pid "$d/run/slurmd.pid") &&
    -z $(live_pid "$d/munge/munged.pid") ]] ||
    die "cannot start: a cluster is already running in $d (local_cluster.sh stop $d)"
  node=$(hostname -s)
  cpus=${LOCAL_SLURM_CPUS:-$(nproc)}
  timeout_s=${LOCAL_SLURM_START_TIMEOUT:-30}
  pick_ports

  mkdir -p "$d/state" "$d/spool" "$d/log" "$d/run" "$d/munge" "$d/munge-socket"
  chmod 755 "$d" "$d/munge-socket"
  chmod 700 "$d/munge"

  # From here on a failure stops whatever was started.
  starting_dir=$d
  trap 'stop_after_failed_start $?' EXIT

  # A private munge key and daemon: nothing shared with a system munged.
  if [[ ! -s $d/munge/munge.key ]]; then
    if command -v mungekey >/dev/null; then
      mungekey --create --keyfile="$d/munge/munge.key" ||
        die "cannot start: mungekey could not create $d/munge/munge.key"
    else
      (umask 077 && head -c 1024 /dev/urandom >"$d/munge/munge.key")
    fi
  fi
  chmod 600 "$d/munge/munge.key"
  local socket=$d/munge-socket/munge.socket
  munged --socket="$socket" --key-file="$d/munge/munge.key" --pid-file="$d/munge/munged.pid" \
    --log-file="$d/munge/munged.log" --seed-file="$d/munge/munged.seed" ||
    die "cannot start: munged failed (log: $d/munge/munged.log)"
  munge -S "$socket" -n | unmunge -S "$socket" >"$d/log/munge-check.txt" 2>&1 ||
    die "cannot start: munge credential round trip failed: $(head -n 3 "$d/log/munge-check.txt")"

  write_conf "$d" "$node" "$cpus"
  export SLURM_CONF
  SLURM_CONF=$(conf_of "$d")
  slurmctld -f "$SLURM_CONF" || die "cannot start: slurmctld -f $SLURM_CONF failed (exit $?)"
  slurmd -f "$SLURM_CONF" || die "cannot start: slurmd -f $SLURM_CONF failed (exit $?)"

  deadline=$((SECONDS + timeout_s))
  while :; do
    state=$(node_state "$node")
    [[ $state == idle ]] && break
    for pid in slurmctld slurmd; do
      [[ -n $(live_pid "$d/run/$pid.pid") ]] ||
        die "cannot start: $pid exited (node state '${state:-unknown}')"
    done
    if ((SECONDS >= deadline)); then
      log "node $node is '${state:-unknown}', not idle, after ${timeout_s} s:"
      timeout 10 scontrol show node "$node" >&2 || true
      die "cannot start: node $node did not become idle in ${timeout_s} s"
    fi
    sleep 0.5
  done
  trap - EXIT
  log "node $node idle: ${cpus} CPUs, slurmctld port $ctld_port, slurmd port $slurmd_port"
  log "use it with: export SLURM_CONF=$SLURM_CONF"
}

do_status() {
  local d=$1 name pid
  d=$(cd "$d" && pwd)
  export SLURM_CONF
  SLURM_CONF=$(conf_of "$d")
  for name in munge/munged run/slurmctld run/slurmd; do
    pid=$(live_pid "$d/$name.pid")
    if [[ -n $pid ]]; then echo "${name#*/}: running (pid $pid)"; else echo "${name#*/}: not running"; fi
  done
  if [[ -n $(live_pid "$d/run/slurmctld.pid") ]]; then
    timeout 10 sinfo -N || true
    timeout 10 squeue || true
  fi
}

case $action in
  start) do_start "$dir" ;;
  stop) do_stop "$dir" ;;
  status) do_status "$dir" ;;
  env)
    [[ -f $(conf_of "$dir") ]] || die "no slurm.conf in $dir (local_cluster.sh start $dir)"
    echo "export SLURM_CONF=$(cd "$dir" && pwd)/slurm.conf"
    ;;
  *) usage ;;
esac
