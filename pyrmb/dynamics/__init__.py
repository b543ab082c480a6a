"""Sedimentation in time: the system, its loads, the time stepping and its observers.

``initial`` (the initial configuration from the options and its box), ``system``
(assembling the system from the options: box, backend, mobility problem, loads), ``steric``
(the steric repulsion), ``sedimentation`` (the TS right-hand side), ``multistep`` (Adams-Bashforth 2), ``ts_adapt``,
``simulation`` (the time integration object) and ``observers`` (what watches the steps).
"""
