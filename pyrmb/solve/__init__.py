"""The mobility problem of rigid multiblobs and its Krylov solve (docs/numerics.md).

``saddle`` (the saddle-point system and its PETSc KSP), ``preconditioners`` (PCPYTHON
contexts), ``pair_deflation`` and ``multipole_deflation`` (coarse spaces), ``guess`` (initial
guesses from earlier solutions), ``presets`` (the solver options files shipped with pyrmb).
"""
