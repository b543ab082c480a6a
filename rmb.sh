#!/usr/bin/env bash
# pyrmb set-up and entry points on Debian 12.  Every command first makes sure that the Debian
# packages, the .venv and the editable install exist (idempotent, about a second when done).
#
#   ./rmb.sh main     set up, then run the main job (small default sedimentation run + plots)
#   ./rmb.sh test     set up, then ruff (lint, format check) and the default test suite (fast; includes the MPI tests)
#   ./rmb.sh slow     set up, then run the slow physics checks (pytest -m slow)
#   ./rmb.sh bench    set up, then run the benchmarks (python -m pyrmb bench all)
#   ./rmb.sh setup    only the set-up
#   ./rmb.sh env CMD  run CMD inside the project environment (e.g. ./rmb.sh env mpirun -n 2 python -m pyrmb ...)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"

DEBIAN_PACKAGES="python3-petsc4py python3-petsc4py-real python3-mpi4py python3-h5py-mpi python3-numpy
 python3-scipy python3-pytest python3-venv python3-pip openmpi-bin python3-mpi4py-fft python3-numba
 python3-matplotlib"
PETSC_PY=/usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-real/lib/python3/dist-packages
VENV="$here/.venv"
RUFF_VERSION=0.17.7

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

cmd="${1:-}"; [ $# -gt 0 ] && shift
case "$cmd" in
    setup) setup ;;
    main)  setup; exec python -m pyrmb main "$@" ;;
    test)  setup; ruff check --quiet . && ruff format --check --quiet . && python -m pytest -q -m "not slow" "$@"; ;;
    slow)  setup; DEBIAN_PACKAGES="paraview xvfb" setup_debian; exec python -m pytest -q -m slow "$@" ;;
    bench) setup; exec python -m pyrmb bench all "$@" ;;
    env)   setup; exec "$@" ;;
    *) sed -n '2,11p' "$0"; exit 2 ;;
esac
