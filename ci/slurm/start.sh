#!/usr/bin/env bash
# A one-node SLURM on this machine, for testing the workflow's SLURM profile
# (tests/test_slurm.py; .ci/run runs it).  Without systemd: munged, slurmctld
# and slurmd are started directly, controller and node on 127.0.0.1.
#
#   ci/slurm/start.sh          install what is missing (Debian: slurmctld slurmd
#                              slurm-client munge), start munge and SLURM, wait
#                              until the node is idle; nothing to do if running
#   ci/slurm/start.sh stop     stop what start started (also ci/slurm/stop.sh)
#   ci/slurm/start.sh status   exit 0 if the test cluster answers
#
# The node gets this machine's CPU count (nproc) and memory (MemTotal), one
# partition `debug`, no accounting (squeue, not sacct, reports job states;
# MinJobAge is a day so that finished jobs stay visible).  The configuration
# goes to /etc/slurm/slurm.conf (where the SLURM commands look for it; an
# existing slurm.conf not written by this script is never touched), the state
# and the daemons' logs to $CDEM_SLURM_STATE (default /var/tmp/cdem-slurm).
# Runs as root (through sudo otherwise).  Exit status 0: the cluster is up;
# 1: it could not be started (the reason on stderr).
set -euo pipefail

ACTION="${1:-start}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
STATE="${CDEM_SLURM_STATE:-/var/tmp/cdem-slurm}"
CONF=/etc/slurm/slurm.conf
MARKER="cdem-test-cluster"
PACKAGES=(slurmctld slurmd slurm-client munge)

say() { echo "ci/slurm: $*" >&2; }
die() {
    say "$*"
    exit 1
}

if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null 2>&1 || die "must run as root (no sudo here)"
    exec sudo env "CDEM_SLURM_STATE=$STATE" bash "$0" "$@"
fi
export PATH="/usr/sbin:/usr/bin:/sbin:/bin:$PATH"

# pid of a daemon from its pid file, if it is alive
alive() {
    local pid
    [ -s "$1" ] || return 1
    pid="$(cat "$1")"
    [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null
}

stop_pidfile() { # pidfile name
    local pid i
    alive "$1" || {
        rm -f "$1"
        return 0
    }
    pid="$(cat "$1")"
    kill "$pid" 2>/dev/null || true
    for i in $(seq 1 50); do
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.2
    done
    if kill -0 "$pid" 2>/dev/null; then
        say "$2 ($pid) did not stop on SIGTERM; killing it"
        kill -9 "$pid" 2>/dev/null || true
    fi
    rm -f "$1"
    say "stopped $2"
}

munge_ok() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }
ours() { [ -f "$CONF" ] && grep -q "$MARKER" "$CONF"; }
cluster_ok() { ours && alive "$STATE/slurmctld.pid" && alive "$STATE/slurmd.pid" && sinfo -h >/dev/null 2>&1; }

stop() {
    # slurmd first (it kills the job steps it runs), then the controller,
    # then munged if this script started it.
    stop_pidfile "$STATE/slurmd.pid" slurmd
    stop_pidfile "$STATE/slurmctld.pid" slurmctld
    if [ -f "$STATE/munged.started" ]; then
        stop_pidfile /run/munge/munged.pid munged
        rm -f "$STATE/munged.started"
    fi
    if ours; then rm -f "$CONF"; fi
    rm -rf "$STATE/ctld" "$STATE/d"
}

install_missing() {
    local missing=0 cmd
    for cmd in slurmctld slurmd sbatch squeue scancel munged munge; do
        command -v "$cmd" >/dev/null 2>&1 || missing=1
    done
    [ "$missing" -eq 0 ] && return 0
    command -v apt-get >/dev/null 2>&1 || die "SLURM or munge is missing and there is no apt-get to install ${PACKAGES[*]}"
    say "installing ${PACKAGES[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null || die "apt-get update failed"
    apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}" >/dev/null || die "apt-get install ${PACKAGES[*]} failed"
}

start_munge() {
    if munge_ok; then return 0; fi
    id munge >/dev/null 2>&1 || die "no munge user (is the munge package installed?)"
    # munged refuses to run unless its directories belong to the munge user
    install -d -o munge -g munge -m 0755 /run/munge
    install -d -o munge -g munge -m 0700 /etc/munge /var/lib/munge /var/log/munge
    if [ ! -s /etc/munge/munge.key ]; then
        say "creating a munge key"
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    chown munge:munge /etc/munge/munge.key
    chmod 0400 /etc/munge/munge.key
    rm -f /run/munge/munged.pid
    runuser -u munge -- munged || die "munged did not start (see /var/log/munge/munged.log)"
    touch "$STATE/munged.started"
    for _ in $(seq 1 50); do
        munge_ok && return 0
        sleep 0.2
    done
    die "munged started but munge -n | unmunge fails (see /var/log/munge/munged.log)"
}

write_conf() {
    local host cpus mem tmp
    host="$(hostname -s)"
    cpus="$(nproc)"
    mem="$(awk '/^MemTotal:/ {print int($2 / 1024)}' /proc/meminfo)"
    if [ -f "$CONF" ] && ! ours; then
        die "$CONF exists and was not written by this script; not touching a real SLURM configuration"
    fi
    mkdir -p /etc/slurm
    tmp="$(mktemp)"
    sed -e "s|@HOST@|$host|g" -e "s|@CPUS@|$cpus|g" -e "s|@MEM_MB@|$mem|g" -e "s|@STATE@|$STATE|g" \
        "$HERE/slurm.conf.in" >"$tmp"
    if [ -f "$CONF" ] && cmp -s "$tmp" "$CONF"; then
        rm -f "$tmp"
        return 1 # unchanged
    fi
    install -m 0644 "$tmp" "$CONF"
    rm -f "$tmp"
    say "wrote $CONF: node $host, $cpus CPUs, $mem MB, partition debug"
    return 0
}

start() {
    install_missing
    mkdir -p "$STATE"
    start_munge
    if write_conf; then
        # a new or changed configuration: (re)start both daemons with it
        stop_pidfile "$STATE/slurmd.pid" slurmd
        stop_pidfile "$STATE/slurmctld.pid" slurmctld
    fi
    mkdir -p "$STATE/ctld" "$STATE/d"
    if ! alive "$STATE/slurmctld.pid"; then
        slurmctld -i || die "slurmctld did not start: $(tail -n 20 "$STATE/slurmctld.log" 2>/dev/null)"
    fi
    for _ in $(seq 1 50); do
        scontrol ping 2>/dev/null | grep -q "is UP" && break
        sleep 0.2
    done
    scontrol ping 2>/dev/null | grep -q "is UP" || die "slurmctld does not answer: $(tail -n 20 "$STATE/slurmctld.log" 2>/dev/null)"
    if ! alive "$STATE/slurmd.pid"; then
        slurmd || die "slurmd did not start: $(tail -n 20 "$STATE/slurmd.log" 2>/dev/null)"
    fi
    # the node registers and becomes idle (ReturnToService=2); a drained node
    # from an earlier run is resumed
    local state=""
    for _ in $(seq 1 150); do
        state="$(sinfo -h -N -o %T 2>/dev/null | head -n 1)"
        case "$state" in
        idle | mixed | allocated) break ;;
        drain* | down*) scontrol update nodename="$(hostname -s)" state=resume 2>/dev/null || true ;;
        esac
        sleep 0.2
    done
    case "$state" in
    idle | mixed | allocated) ;;
    *) die "the node is '$state', not idle: $(sinfo -h -N -o '%T %E' 2>/dev/null) $(tail -n 20 "$STATE/slurmd.log" 2>/dev/null)" ;;
    esac
    say "up: $(sinfo --version), $(munged --version 2>&1 | head -n 1); node $(sinfo -h -N -o '%N %c CPUs %m MB %T')"
}

case "$ACTION" in
start) start ;;
stop) stop ;;
status) cluster_ok ;;
*) die "usage: $0 [start|stop|status]" ;;
esac
