"""Experiments beside the time integration: solver tuning and static ensembles.

``tuning`` (several solver presets on one configuration) and ``static_ensemble`` (the
instantaneous settling speed of equilibrium suspensions, their statistics and files: the
``sample`` command).
"""
