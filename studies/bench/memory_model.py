"""Peak memory of short runs against pyrmb.memory's estimate, and the fit of its constants.

Each case is a fresh ``python -m pyrmb run`` (runs/spheres.opts, -rmb_steps 1, a short Monte
Carlo) pinned to one core; its peak resident set size is the ru_maxrss that os.wait4 reports
for it (for ``mpirun``: the largest of its ranks).  The table gives the measured peak beside the
estimate of pyrmb.memory (pyrmb.memory.peak_of its items) and their ratio; with --fit the
constants (bytes of the base and of the Ewald set-up's transients, per blob, per pair, per grid
point; the per-body cost is kept) are fitted by least squares on the relative errors of the
one-rank cases (bounded below by 0) and printed; --table FILE takes the peaks from a table the
script printed before instead of running the cases.

    ./rmb.sh env python studies/bench/memory_model.py --fit
    ./rmb.sh env python studies/bench/memory_model.py --cases s42-216-0.1,s42-1000-0.1-np2
    ./rmb.sh env python studies/bench/memory_model.py --table earlier_output.txt --fit

Table and constants: docs/performance.md#memory-per-rank-the-estimate-before-set-up.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time


HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, ROOT)

from pyrmb import memory  # noqa: E402
from pyrmb.option_text import read_options_file  # noqa: E402
from pyrmb.options import read_config  # noqa: E402

#: The run definition of every case (its -rmb_shapes, -rmb_phi and extras override it).
OPTIONS_FILE = os.path.join(ROOT, "runs", "spheres.opts")
#: What makes the runs short: one rk2a step (two solves), a short Monte Carlo, no output lines.
SHORT = ["-rmb_t_end", "0", "-rmb_steps", "1", "-rmb_mc_sweeps", "20", "-rmb_quiet"]
#: The core the runs are pinned to.
CORE = "0"

#: name -> (shapes, phi, extra options, ranks)
CASES = {
    "s42-64-0.1": ("sphere42:64", 0.1, [], 1),
    "s42-216-0.1": ("sphere42:216", 0.1, [], 1),
    "s42-512-0.1": ("sphere42:512", 0.1, [], 1),
    "s42-1000-0.1": ("sphere42:1000", 0.1, [], 1),
    "s42-64-0.4": ("sphere42:64", 0.4, [], 1),
    "s42-216-0.4": ("sphere42:216", 0.4, [], 1),
    "s42-512-0.4": ("sphere42:512", 0.4, [], 1),
    "s42-1000-0.4": ("sphere42:1000", 0.4, [], 1),
    "c125-125-0.1": ("cube125:125", 0.1, [], 1),
    "c125-343-0.1": ("cube125:343", 0.1, [], 1),
    # a given xi moves the cost between the grid (large xi) and the pairs (small xi)
    "s42-216-0.1-xi0.6": ("sphere42:216", 0.1, ["-rmb_ewald_xi", "0.6"], 1),
    "s42-216-0.1-xi2.4": ("sphere42:216", 0.1, ["-rmb_ewald_xi", "2.4"], 1),
    "s42-216-free": ("sphere42:216", 0.1, ["-rmb_mobility", "free"], 1),
    "s42-1000-0.1-np2": ("sphere42:1000", 0.1, [], 2),
}


def case_options(name):
    """The command-line options of a case (after -options_file) and its rank count."""
    shapes, phi, extra, ranks = CASES[name]
    return ["-rmb_shapes", shapes, "-rmb_phi", str(phi), *extra, *SHORT], ranks


def case_config(name):
    """The Config of a case (the options file with the case's options over it)."""
    argv, _ = case_options(name)
    given = {key[1:]: value for _, key, value in read_options_file(OPTIONS_FILE)}
    for key, value in zip(argv[::2], argv[1::2]):
        given[key[1:]] = value
    given.pop("rmb_quiet", None)
    return read_config(given)


def measure(name, workdir):
    """Peak RSS (bytes) and wall seconds of one run of the case (a fresh process)."""
    argv, ranks = case_options(name)
    out = os.path.join(workdir, name)
    run = [sys.executable, "-m", "pyrmb", "run", "-options_file", OPTIONS_FILE, *argv, "-rmb_output", out]
    if ranks > 1:
        run = ["mpirun", "--oversubscribe", "--bind-to", "none", "-n", str(ranks), *run]
    cmd = ["taskset", "-c", CORE, *run]
    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    t0 = time.time()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    text = proc.stdout.read().decode(errors="replace")
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise RuntimeError(f"{name}: exit {proc.returncode}\n{text}")
    shutil.rmtree(out, ignore_errors=True)
    return usage.ru_maxrss * 1024.0, time.time() - t0


#: The fitted constants of pyrmb.memory and the items they multiply (the per-body cost is small
#: and kept at its value).
FITTED = {
    "BASE_BYTES": "base",
    "EWALD_SETUP_BYTES": "ewald_setup",
    "BLOB_BYTES": "blobs",
    "PAIR_BYTES": "pairs",
    "GRID_POINT_BYTES": "grid",
}


def unit_items(name):
    """The items of a case per unit of each fitted constant (estimate_items with them set to 1)."""
    saved = {k: getattr(memory, k) for k in FITTED}
    try:
        for k in FITTED:
            setattr(memory, k, 1.0)
        _, ranks = case_options(name)
        return memory.run_estimate(case_config(name), ranks)["items"]
    finally:
        for k, v in saved.items():
            setattr(memory, k, v)


def model_bytes(constants, units):
    """pyrmb.memory.peak_of the items of `units` (unit_items) scaled by `constants`."""
    items = dict(units)
    for k, item in FITTED.items():
        items[item] = constants[k] * units[item]
    return memory.peak_of(items)


def fit(rows):
    """The constants of FITTED minimising the relative errors of the one-rank rows (>= 0)."""
    from scipy.optimize import least_squares

    units = [(unit_items(name), peak) for name, peak in rows if case_options(name)[1] == 1]
    start = {k: getattr(memory, k) for k in FITTED}

    def residuals(x):
        c = {k: v * start[k] for k, v in zip(FITTED, x)}
        return [model_bytes(c, u) / peak - 1.0 for u, peak in units]

    x = least_squares(residuals, [1.0] * len(FITTED), bounds=(0.0, float("inf"))).x
    return {k: v * start[k] for k, v in zip(FITTED, x)}


def read_table(path):
    """(case, peak bytes) of the rows of a table this script printed."""
    rows = []
    with open(path) as f:
        for line in f:
            words = line.split()
            if words and words[0] in CASES:
                rows.append((words[0], float(words[5]) * 1e6))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    parser.add_argument("--fit", action="store_true", help="fit the constants and print them")
    parser.add_argument("--table", help="take the measured peaks from a table this script printed (no runs)")
    args = parser.parse_args(argv)
    if args.table:
        measured = read_table(args.table)
    else:
        measured = []
        with tempfile.TemporaryDirectory(prefix="pyrmb_memory_") as workdir:
            for name in [n for n in args.cases.split(",") if n]:
                peak, wall = measure(name, workdir)
                print(f"# {name}: peak {peak / 1e6:.0f} MB, wall {wall:.1f} s", flush=True)
                measured.append((name, peak))
    print(
        f"{'case':20s} {'ranks':>5s} {'blobs':>7s} {'grid':>5s} {'pairs':>9s} "
        f"{'peak MB':>8s} {'model MB':>8s} {'model/peak':>10s}"
    )
    ratios = []
    for name, peak in measured:
        ranks = case_options(name)[1]
        est = memory.run_estimate(case_config(name), ranks)
        ratios.append(est["bytes"] / peak)
        print(
            f"{name:20s} {ranks:5d} {est['n_blobs']:7d} {est['grid']:5d} {est['n_pairs']:9.3g} "
            f"{peak / 1e6:8.0f} {est['bytes'] / 1e6:8.0f} {ratios[-1]:10.2f}"
        )
    print(f"model/peak: {min(ratios):.2f} .. {max(ratios):.2f}")
    if args.fit:
        for k, v in fit(measured).items():
            print(f"{k} = {v:.4g}")


if __name__ == "__main__":
    main()
