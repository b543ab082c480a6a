#!/usr/bin/env bash
# pyrmb set-up and entry points on Debian 12.  Every command first makes sure that the Debian
# packages, the .venv and the editable install exist (idempotent, about a second when done).
#
#   ./rmb.sh main     set up, then run the main job (small default sedimentation run + plots)
#   ./rmb.sh test     set up, then ruff (lint, format check) and the default test suite (fast; includes the MPI tests)
#   ./rmb.sh slow     set up, then run the slow physics checks (pytest -m slow)
#   ./rmb.sh bench    set up, then run the benchmarks (python -m pyrmb bench all)
#   ./rmb.sh slurm    set up, start a one-node SLURM cluster in a temporary folder, run tests/slurm against it (root)
#   ./rmb.sh setup    only the set-up
#   ./rmb.sh env CMD  run CMD inside the project environment (e.g. ./rmb.sh env mpirun -n 2 python -m pyrmb ...)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"

DEBIAN_PACKAGES="python3-petsc4py python3-petsc4py-real python3-mpi4py python3-h5py-mpi python3-numpy
 python3-scipy python3-pytest python3-venv python3-pip openmpi-bin python3-mpi4py-fft python3-numba
 python3-matplotlib python3-hypothesis python3-pytest-xdist"
PETSC_PY=/usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-real/lib/python3/dist-packages
VENV="$here/.venv"
RUFF_VERSION=0.17.7
# pytest-xdist workers of ./rmb.sh test, one per core of the 2-core machines; each test file runs in one
# worker, its tests in their order (--dist loadfile); `./rmb.sh test -n 0` runs the suite in one process
# (docs/performance.md#the-test-suites)
TEST_WORKERS=2

setup_debian() {
    local missing=""
    for p in $DEBIAN_PACKAGES; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
    done
    [ -z "$missing" ] && return 0
    echo "rmb.sh: installing Debian packages:$missing" >&2
    local sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq $missing >/dev/null
}

setup_venv() {
    if [ ! -x "$VENV/bin/python" ]; then
        echo "rmb.sh: creating $VENV" >&2
        /usr/bin/python3 -m venv --system-site-packages "$VENV"
    fi
    local site; site="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
    # Debian's petsc4py lives outside sys.path unless PETSC_DIR is set: a .pth file adds it.
    [ -f "$site/debian-petsc4py.pth" ] || echo "$PETSC_PY" > "$site/debian-petsc4py.pth"
    # Checked from / so that the source tree itself does not answer the import.
    # ruff (the linter and formatter of the test command), from PyPI, pinned
    if [ ! -x "$VENV/bin/ruff" ] || [ "$("$VENV/bin/ruff" --version 2>/dev/null)" != "ruff $RUFF_VERSION" ]; then
        echo "rmb.sh: pip install ruff==$RUFF_VERSION" >&2
        "$VENV/bin/pip" install -q "ruff==$RUFF_VERSION" >/dev/null
    fi
    if [ "$(cd / && "$VENV/bin/python" -c 'import pyrmb, os; print(os.path.dirname(os.path.dirname(pyrmb.__file__)))' 2>/dev/null)" != "$here" ]; then
        echo "rmb.sh: pip install -e ." >&2
        "$VENV/bin/pip" install -q --no-deps --no-build-isolation -e . >/dev/null
    fi
}

setup_env() {
    export PATH="$VENV/bin:$PATH"
    export PETSC_DIR=/usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-real
    if [ "$(id -u)" -eq 0 ]; then
        export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
    fi
    export OMPI_MCA_rmaps_base_oversubscribe=1   # allow -n 3, -n 4 on the 2-core machines
    export OMPI_MCA_btl_vader_single_copy_mechanism=none
    export MPLBACKEND=Agg
    export NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING=1   # no ANSI codes on stdout (colorama)
}

setup() { setup_debian; setup_venv; setup_env; }

# ./rmb.sh slurm: Debian's SLURM and munge, a one-node cluster of this machine whose every file
# (key, socket, slurm.conf, state, spool, pid and log files) is in a temporary folder, on two
# free ports; the tests marked slurm (tests/slurm) run against it with SLURM_CONF set, and every
# daemon is stopped by its pid when the command ends, also on a failure (docs/campaigns.md).
SLURM_PACKAGES="slurmctld slurmd slurm-client munge libpmix-dev"
SLURM_CPUS=2
SLURM_READY_SECONDS=60   # for slurmctld to answer and the node to be idle
SLURM_DRAIN_SECONDS=60   # for the jobs left at the end to go, before the daemons stop
SLURM_DIR="" SLURM_PIDS=""

slurm_stop() {
    local rc=$? pid i
    if [ -n "$SLURM_DIR" ] && [ -f "$SLURM_DIR/slurm.conf" ] && [ -n "$SLURM_PIDS" ]; then
        SLURM_CONF="$SLURM_DIR/slurm.conf" scancel --user="$(id -un)" 2>/dev/null || true
        for ((i = 0; i < SLURM_DRAIN_SECONDS; i++)); do
            [ -z "$(SLURM_CONF="$SLURM_DIR/slurm.conf" squeue -h 2>/dev/null)" ] && break
            sleep 1
        done
    fi
    for pid in $SLURM_PIDS; do kill "$pid" 2>/dev/null || true; done
    for pid in $SLURM_PIDS; do
        for ((i = 0; i < SLURM_DRAIN_SECONDS * 10; i++)); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.1
        done
        kill -KILL "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    done
    SLURM_PIDS=""
    if [ "$rc" -eq 0 ] && [ -n "$SLURM_DIR" ]; then
        rm -rf "$SLURM_DIR"
    elif [ -n "$SLURM_DIR" ]; then
        echo "rmb.sh slurm: exit $rc; the cluster's files and logs are kept in $SLURM_DIR" >&2
    fi
    return "$rc"
}

slurm_start() {
    local d="$SLURM_DIR" host ports i
    host="$(hostname -s)"
    read -r -a ports < <(python3 -c 'import socket
s = [socket.socket() for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*(x.getsockname()[1] for x in s))')
    mkdir -p "$d/munge" "$d/state" "$d/spool"
    chmod 755 "$d" "$d/munge"   # munged: every folder above its socket must be searchable by all
    mungekey --create --keyfile="$d/munge/munge.key"
    chmod 600 "$d/munge/munge.key"
    munged --foreground --socket="$d/munge/socket" --key-file="$d/munge/munge.key" \
        --pid-file="$d/munge/munged.pid" --log-file="$d/munge/munged.log" \
        --seed-file="$d/munge/munged.seed" >"$d/munged.out" 2>&1 &
    SLURM_PIDS="$SLURM_PIDS $!"
    cat >"$d/slurm.conf" <<EOF
# one-node test cluster of ./rmb.sh slurm (every file in $d)
ClusterName=rmbtest
SlurmctldHost=$host
SlurmUser=$(id -un)
SlurmctldPort=${ports[0]}
SlurmdPort=${ports[1]}
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$d/munge/socket
StateSaveLocation=$d/state
SlurmdSpoolDir=$d/spool
SlurmctldPidFile=$d/slurmctld.pid
SlurmdPidFile=$d/slurmd.pid
SlurmctldLogFile=$d/slurmctld.log
SlurmdLogFile=$d/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SlurmdParameters=config_overrides
MpiDefault=none
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MailProg=/bin/true
NodeName=$host CPUs=$SLURM_CPUS State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    export SLURM_CONF="$d/slurm.conf"
    for ((i = 0; i < SLURM_READY_SECONDS * 10; i++)); do
        [ -S "$d/munge/socket" ] && break
        sleep 0.1
    done
    slurmctld -D -f "$SLURM_CONF" >"$d/slurmctld.out" 2>&1 &
    SLURM_PIDS="$SLURM_PIDS $!"
    slurmd -D -f "$SLURM_CONF" >"$d/slurmd.out" 2>&1 &
    SLURM_PIDS="$SLURM_PIDS $!"
    for ((i = 0; i < SLURM_READY_SECONDS; i++)); do
        [ "$(sinfo -h -o %T 2>/dev/null)" = "idle" ] && return 0
        sleep 1
    done
    echo "rmb.sh slurm: the node is not idle after $SLURM_READY_SECONDS s (sinfo: $(sinfo -h -o %T 2>&1))" >&2
    tail -n 5 "$d"/*.out >&2
    return 1
}

slurm_tests() {
    [ "$(id -u)" -eq 0 ] || { echo "rmb.sh slurm: needs root (slurmd starts the jobs)" >&2; exit 2; }
    DEBIAN_PACKAGES="$SLURM_PACKAGES" setup_debian
    SLURM_DIR="$(mktemp -d "${TMPDIR:-/tmp}/rmb-slurm.XXXXXX")"
    trap slurm_stop EXIT
    trap 'exit 130' INT
    trap 'exit 143' TERM
    local t0=$SECONDS
    slurm_start
    echo "rmb.sh slurm: cluster up in $((SECONDS - t0)) s ($SLURM_CONF)" >&2
    python -m pytest -q -m slurm tests/slurm "$@"
}

cmd="${1:-}"; [ $# -gt 0 ] && shift
case "$cmd" in
    setup) setup ;;
    main)  setup; exec python -m pyrmb main "$@" ;;
    test)  setup; ruff check --quiet . && ruff format --check --quiet . && python -m pytest -q -m "not slow and not slurm" -n "$TEST_WORKERS" --dist loadfile "$@"; ;;
    slow)  setup; DEBIAN_PACKAGES="paraview xvfb" setup_debian; exec python -m pytest -q -m "slow and not slurm" "$@" ;;
    slurm) setup; slurm_tests "$@" ;;
    bench) setup; exec python -m pyrmb bench all "$@" ;;
    env)   setup; exec "$@" ;;
    *) sed -n '2,11p' "$0"; exit 2 ;;
esac
