"""Write the relaxed states of the step benchmark (``bench step --state``) as text configurations.

The states are the last frames of production runs (runs/spheres.opts, runs/cubes.opts, seed 1)
after their Monte Carlo start has relaxed; ``bench step`` from a Monte Carlo state times the
first steps of a run, whose solutions change too fast for the initial guess to help
(docs/numerics.md#initial-guess).

    python studies/bench/relaxed_states.py CASE=RUN_FOLDER_OR_H5 ...

writes studies/bench/states/CASE.txt (shape x y z qw qx qy qz per body) and prints its time.
"""

import os
import sys

import h5py

from pyrmb.bodies.configuration import read_configuration, write_text_configuration

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "states")


def main(argv):
    for arg in argv:
        case, src = arg.split("=", 1)
        if os.path.isdir(src):
            src = os.path.join(src, "checkpoint.h5")
        conf = read_configuration(src)
        with h5py.File(src, "r") as f:
            t = float(f.attrs["time"]) if "time" in f.attrs else float("nan")
        out = os.path.join(HERE, f"{case}.txt")
        write_text_configuration(out, conf)
        print(f"{out}: {conf.n_bodies} bodies from {src} (t = {t:.6g} simulation units)")


if __name__ == "__main__":
    main(sys.argv[1:])
