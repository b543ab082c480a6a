"""The blob mobility backends of -rmb_mobility: the registry, its factories, -rmb_ewald_tune/view.

``BACKENDS`` maps the name of -rmb_mobility to a factory(layout, config, L) of the backend
(``free``: :class:`pyrmb.free_space.FreeSpaceRPY`; ``periodic``:
:class:`pyrmb.periodic.PeriodicRPY` from -rmb_ewald_tol and -rmb_ewald_xi);
:func:`tune_and_view` applies -rmb_ewald_tune and -rmb_ewald_view to a periodic backend at a
state.  :class:`pyrmb.system.System` makes its backend through them.
"""

import logging

import numpy as np

from .free_space import FreeSpaceRPY
from .quaternion import rotation_matrix

_log = logging.getLogger(__name__)

__all__ = ["BACKENDS", "make_backend", "tune_and_view"]


def _free(layout, config, L):
    return FreeSpaceRPY(layout, eta=config.eta)


def _periodic(layout, config, L):
    from .periodic import PeriodicRPY, check_box
    from .periodic.rigid_pairs import RigidBodies

    check_box(L, max(2 * (np.linalg.norm(s.r_ref, axis=1).max() + s.a) for s in layout.shapes))
    radii = sorted({float(s.a) for s in layout.shapes})
    return PeriodicRPY(
        layout.comm,
        L,
        radii,
        eta=config.eta,
        tol=config.ewald_tol,
        xi=config.ewald_xi or None,
        n_blobs=layout.n_blobs,
        window=config.ewald_window,
        bodies=RigidBodies.from_layout(layout),
    )


#: -rmb_mobility NAME -> factory(layout, config, L)
BACKENDS = {"free": _free, "periodic": _periodic}


def make_backend(layout, config, L):
    """The blob mobility backend of -rmb_mobility.

    The blob mobility backend of -rmb_mobility for `layout` in the box of side L (0: free
    space), with no -rmb_ewald_tune/-rmb_ewald_view.
    """
    return BACKENDS[config.mobility](layout, config, L)


def tune_and_view(layout, config, L, backend, q, theta):
    """-rmb_ewald_tune and -rmb_ewald_view on a periodic backend at a state (collective).

    Parameters
    ----------
    layout : pyrmb.layout.BodyLayout
    config : pyrmb.options.Config
        ``ewald_tune``, ``ewald_view``, ``eta`` and ``ewald_tol`` are used.
    L : float
        Box side (units of R).
    backend : pyrmb.periodic.PeriodicRPY
        Destroyed when -rmb_ewald_tune replaces it.
    q, theta : ndarray, (m, 3) and (m, 4)
        Centres and unit quaternions of the rank's bodies.

    Returns
    -------
    pyrmb.periodic.PeriodicRPY
        The backend of the fastest xi with -rmb_ewald_tune (its table is logged), else
        `backend`; with -rmb_ewald_view its parameters are logged.
    """
    from .periodic import PeriodicRPY
    from .periodic.xi_tuning import PRODUCTS_PER_UPDATE, UPDATES_PER_BUILD

    if config.ewald_tune:
        r = layout.blob_positions(np.asarray(q), rotation_matrix(np.asarray(theta)))
        backend.destroy()
        backend, table = PeriodicRPY.tune(
            layout.comm,
            L,
            backend.params.radii,
            r,
            layout.blob_radius,
            eta=config.eta,
            tol=config.ewald_tol,
            window=config.ewald_window,
            bodies=backend.bodies,
        )
        _log.info(
            "# -rmb_ewald_tune: xi, grid M, r_c, ms per product, per update (a refresh and "
            f"1/{UPDATES_PER_BUILD} of a list build), per step (the update and {PRODUCTS_PER_UPDATE} products)"
        )
        for xi, M, rc, t, tu, ts in table:
            _log.info(
                f"#   xi {xi:.4f}  M {M:4d}  r_c {rc:.3f}  {1e3 * t:8.2f} {1e3 * tu:8.2f} {1e3 * ts:8.2f} ms"
                + ("  <- kept" if xi == backend.params.xi else "")
            )
    if config.ewald_view:
        _log.info(backend.view())
    return backend
