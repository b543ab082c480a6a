"""Published reference values that more than one module draws or prints.

The values, their sources and the tests that assert them are listed in docs/validation.md; this
module is their one home in the code.  Plain Python data only (no numpy, no PETSc), so the
commands and the analysis both import it.
"""

__all__ = ["TWO_SPHERES_EXACT"]

#: Exact U/U0 of two equal rigid spheres settling in unbounded fluid, by line of centres
#: ("vertical": along gravity, "horizontal": across it, torque-free) and centre distance r/R
#: (docs/validation.md#two-spheres: Stimson & Jeffery 1926 for the vertical line of centres, the
#: two-sphere multipole solution for the horizontal one).  U0 is the speed of one sphere alone.
TWO_SPHERES_EXACT = {
    "vertical": {2.01: 1.548654, 2.1: 1.536334, 3.0: 1.432040, 6.0: 1.242666, 10.0: 1.148632},
    "horizontal": {2.01: 1.403397, 2.1: 1.391738, 3.0: 1.266802, 6.0: 1.127291, 10.0: 1.075499},
}
