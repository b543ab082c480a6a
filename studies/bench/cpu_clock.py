"""Run ``python -m pyrmb ARGS...`` with every timer reading the CPU time of the process.

On a shared machine the wall time of a benchmark depends on the other jobs; the CPU seconds of
a one-rank run do much less. This replaces ``time.perf_counter`` (which pyrmb's timers use) by
``time.process_time`` before pyrmb is imported, so ``bench step`` prints CPU milliseconds.

    NUMBA_NUM_THREADS=1 python studies/bench/cpu_clock.py bench step --cases cube0.4 --warmup 4 --steps 3
"""

import runpy
import sys
import time

time.perf_counter = time.process_time
sys.argv = ["pyrmb", *sys.argv[1:]]
runpy.run_module("pyrmb", run_name="__main__")
