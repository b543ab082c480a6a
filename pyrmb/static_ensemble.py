"""Static ensembles: the instantaneous settling speed of equilibrium hard-particle suspensions.

For every volume fraction phi, body number M and seed s, the Monte Carlo of the initial
configurations (:func:`pyrmb.packing.equilibrium_configuration`, the same call as ``run``, so
seed s is the t = 0 state of ``run -rmb_seed s``) gives one configuration, and one mobility solve
gives its body velocities under the external force.  As in the run and its analysis
(``pyrmb.analysis.observables``), the velocities of the periodic solver are in the zero-volume-flux
frame (the k = 0 Fourier mode is dropped, docs/formats.md), and

    U_sed = (1/M) sum_p (-u_pz)                                         (all bodies)

normalised by U0, the isolated first species in the same periodic box (the paper's and pyrmb's
convention), and by U_St, the same body in unbounded fluid.  The sample mean over seeds carries
the standard error std(ddof=1)/sqrt(n).

Theories (over U_St, infinite system; values collected in docs/validation.md, 'Hindered settling'):

- Batchelor (1972), dilute random spheres:  U/U_St = 1 - 6.55 phi;
- Hayakawa & Ichiki (1995):  U/U_St = (1-phi)^3 / (1 + 2 phi + 1.492 phi (1-phi)^3);
- Richardson & Zaki, with the paper's fitted exponents:  U/U_St = (1-phi)^n, n = 5.9 (spheres),
  n = 6.2 (cubes);
- finite periodic box of N bodies (Phillips, Brady & Bossis 1988; Ladd 1990):
  U_N = U_inf - FINITE_BOX_COEFFICIENT U_St (phi/N)^(1/3)  (the factor eta0/eta_eff is set to 1,
  the dilute limit).

The infinite system is reached by a straight-line fit of U against x = M^(-1/3) per phi,
U(M) = U_inf + b x (weighted by the standard errors when every point has one); its intercept is
U_inf and the finite-box theory predicts the slope b = -1.76 phi^(1/3) for U/U_St.

This module holds the solves (:class:`StaticSampler`) and the sweep lists; the theories, the
statistics and the fit are :mod:`pyrmb.static_statistics`, the files :mod:`pyrmb.static_tables`
(their names are re-exported here).
"""

from dataclasses import dataclass

import numpy as np

from .static_statistics import (
    FINITE_BOX_COEFFICIENT,
    RZ_EXPONENT,
    extrapolate,
    finite_box_shift,
    fit_line,
    low_mode_oseen_sum,
    summarise,
    theory_columns,
)
from .static_tables import (
    EXTRAPOLATION_FIELDS,
    SAMPLE_FIELDS,
    SUMMARY_FIELDS,
    CASE_PREFIX,
    SampleFile,
    append_sample,
    read_sample_file,
    read_samples,
    repair_samples,
    write_table,
)
from . import value_lists  # the one rule of number lists (a value given twice is an error)
from .value_lists import parse_seeds

__all__ = [
    "SampleRow",
    "parse_real_list",
    "parse_int_list",
    "parse_seeds",
    "scaled_counts",
    "StaticSampler",
    "summarise",
    "extrapolate",
    "fit_line",
    "finite_box_shift",
    "theory_columns",
    "RZ_EXPONENT",
    "FINITE_BOX_COEFFICIENT",
    "SAMPLE_FIELDS",
    "SUMMARY_FIELDS",
    "EXTRAPOLATION_FIELDS",
    "CASE_PREFIX",
    "SampleFile",
    "read_sample_file",
    "read_samples",
    "repair_samples",
    "append_sample",
    "write_table",
    "low_mode_oseen_sum",
]


# ------------------------------------------------------------------------------ sweep parsing
def parse_real_list(text):
    """'0.05,0.1' -> [0.05, 0.1] (:func:`pyrmb.value_lists.parse_real_list`; ValueError)."""
    return value_lists.parse_real_list(text)


def parse_int_list(text):
    """'27,64,125' -> [27, 64, 125] (:func:`pyrmb.value_lists.parse_int_list`; a value twice is a ValueError)."""
    return value_lists.parse_int_list(text)


def scaled_counts(counts, M):
    """Species counts with total M in the proportions of `counts` (largest remainders).

    counts (S,) ints >= 1; M int >= 1 -> list of S ints summing to M.
    """
    counts = np.asarray(counts, dtype=float)
    if M < 1:
        raise ValueError(f"body number {M} must be >= 1")
    exact = M * counts / counts.sum()
    out = np.floor(exact).astype(int)
    order = np.argsort(-(exact - out), kind="stable")
    out[order[: M - out.sum()]] += 1
    return out.tolist()


# ------------------------------------------------------------------------------ the solves
@dataclass
class SampleRow:
    """One configuration's result (see SAMPLE_FIELDS)."""

    phi: float
    M: int
    seed: int
    L: float
    U0: float
    U_St: float
    U_sed: float
    iterations: int
    residual: float
    seconds: float

    def as_dict(self):
        return dict(
            phi=self.phi,
            M=self.M,
            seed=self.seed,
            L=self.L,
            U0=self.U0,
            U_St=self.U_St,
            U_sed=self.U_sed,
            U_over_U0=self.U_sed / self.U0,
            U_over_USt=self.U_sed / self.U_St,
            iterations=self.iterations,
            residual=self.residual,
            seconds=self.seconds,
        )


class StaticSampler:
    """Equilibrium configurations and their mobility solves for one species mix.

    comm: mpi4py communicator of the solves; config: frozen Config (mobility periodic; its
    force, torque, Ewald tolerance and mc_sweeps are used); shapes: list of Shape; counts: the
    species proportions.  sample(phi, M, seed) -> SampleRow (identical on every rank).
    The mobility problem and the reference speeds are built once per (phi, M) and reused over
    seeds (rebuilt when the species order of a mixture changes); every solve starts from a zero
    guess, so a row does not depend on which rows ran before it.
    """

    def __init__(self, comm, config, shapes, counts):
        if config.mobility != "periodic":
            raise ValueError(f"static ensembles need the periodic mobility, got '{config.mobility}'")
        self.comm, self.config, self.shapes, self.counts = comm, config, list(shapes), list(counts)
        self._system, self._key, self._refs = None, None, {}
        force = np.asarray(config.force, dtype=float)
        if not force[2] < 0:
            raise ValueError(f"the force {tuple(force)} must have a negative z component (gravity along -z)")
        self.force = force

    def box_side(self, phi, M):
        """L = (sum_s N_s V_s / phi)^(1/3) for M bodies (packing.box_side)."""
        from .packing import box_side

        return box_side(self.shapes, scaled_counts(self.counts, M), phi)

    def references(self, L):
        """(U0, U_St) of the first species: -u_z alone in the box of side L and in free space."""
        if L not in self._refs:
            from dataclasses import replace
            from .system import isolated_velocity

            shape = self.shapes[0]
            cfg = replace(self.config, ewald_tune=False, ewald_view=False)
            U, _ = isolated_velocity(cfg, shape, L, force=tuple(self.force))
            U_St = -float((shape.body_mobility[:3, :3] @ self.force)[2])
            self._refs[L] = (-float(U[2]), U_St)
        return self._refs[L]

    def configuration(self, phi, M, seed):
        """(Packing, L) of the Monte Carlo, exactly as `run` makes its initial state."""
        from .initial import hard_shape
        from .packing import equilibrium_configuration

        L = self.box_side(phi, M)
        packing = equilibrium_configuration(
            [hard_shape(s) for s in self.shapes],
            scaled_counts(self.counts, M),
            L,
            seed,
            sweeps=self.config.mc_sweeps,
        )
        return packing, L

    def _system_for(self, L, species, q, theta):
        """The System of box L and this species order, made once per key.

        The System of box L and this species order (made at the first configuration of the
        key, with -rmb_ewald_tune/-rmb_ewald_view acting on that configuration).
        """
        from .configuration import Configuration
        from .system import System

        key = (L, tuple(int(s) for s in species))
        if key != self._key:
            if self._system is not None:
                self._system.destroy()
            conf = Configuration(self.shapes, np.asarray(species), q, theta)
            self._system = System(self.comm, self.config, conf, L)
            self._key = key
        return self._system

    def sample(self, phi, M, seed):
        """SampleRow of configuration `seed` at (phi, M)."""
        import time

        t0 = time.perf_counter()
        packing, L = self.configuration(phi, M, seed)
        U0, U_St = self.references(L)
        system = self._system_for(L, packing.species, packing.q, packing.theta)
        lay, problem = system.layout, system.problem
        problem.update(lay.local(packing.q), lay.local(packing.theta))
        U = problem.solve(lay.local(system.loads), zero_guess=True)
        U = lay.allgather_bodies(U)
        info = problem.last
        seconds = self.comm.bcast(time.perf_counter() - t0)
        return SampleRow(
            phi=phi,
            M=M,
            seed=seed,
            L=L,
            U0=U0,
            U_St=U_St,
            U_sed=float(np.mean(-U[:, 2])),
            iterations=int(info["iterations"]),
            residual=float(info["residual"]),
            seconds=seconds,
        )

    def destroy(self):
        """Free the mobility problem and its backend (collective)."""
        if self._system is not None:
            self._system.destroy()
            self._system, self._key = None, None
