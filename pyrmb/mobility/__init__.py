"""The blob mobility M: u = M f for the blobs' forces (docs/numerics.md).

``rpy`` (the free-space Rotne-Prager-Yamakawa tensor), ``free_space`` (direct summation),
``periodic`` (positively split Ewald summation over MPI); the registry of ``-rmb_mobility`` is
``pyrmb.dynamics.system.BACKENDS``.
"""
