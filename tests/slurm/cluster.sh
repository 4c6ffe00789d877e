#!/bin/bash
# A one-node SLURM cluster on localhost, for tests/slurm.rs (run as root, as CI is).
#   cluster.sh install      Debian's slurmctld, slurmd, munge and client (exit 3 if apt cannot)
#   cluster.sh start DIR    munged, then slurmctld and slurmd with DIR/slurm.conf; waits for the node
#   cluster.sh stop DIR     stops what start started
# Every SLURM command then needs SLURM_CONF=DIR/slurm.conf.
set -euo pipefail
command=$1
dir=${2:-}

case $command in
install)
  missing=$(for p in slurmctld slurmd munge slurm-client; do dpkg -s $p >/dev/null 2>&1 || echo $p; done)
  if [ -n "$missing" ]; then
    (apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q $missing) || exit 3
  fi
  ;;
start)
  mkdir -p "$dir"/state "$dir"/spool "$dir"/log
  # munged runs as the munge user; its key comes with the package (postinst).
  test -s /etc/munge/munge.key || mungekey --create --force
  chown munge:munge /etc/munge/munge.key
  install -d -o munge -g munge /run/munge /var/log/munge /var/lib/munge
  pid=/run/munge/munged.pid
  if ! { [ -s $pid ] && kill -0 "$(cat $pid)" 2>/dev/null; }; then runuser -u munge -- /usr/sbin/munged; fi
  host=$(hostname -s)
  cat > "$dir"/slurm.conf <<CONF
ClusterName=idxtest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$dir"/slurm.conf
  slurmctld -c
  slurmd
  for _ in $(seq 60); do
    state=$(sinfo -h -o %t 2>/dev/null || true)
    if [ "$state" = idle ]; then exit 0; fi
    sleep 1
  done
  echo "the node never became idle (state: ${state:-none}); logs in $dir/log" >&2
  exit 1
  ;;
stop)
  for daemon in slurmd slurmctld; do
    if [ -s "$dir/$daemon.pid" ]; then kill "$(cat "$dir/$daemon.pid")" 2>/dev/null || true; fi
  done
  ;;
*)
  echo "usage: cluster.sh install | start DIR | stop DIR" >&2
  exit 2
  ;;
esac
