"""Static ensembles: the instantaneous settling speed of equilibrium hard-particle suspensions.

For every volume fraction phi, body number M and seed s, the Monte Carlo of the initial
configurations (:func:`pyrmb.bodies.packing.equilibrium_configuration`, the same call as ``run``, so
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

The files of ``sample`` (CSV): the per-seed file is appended one row per finished configuration
(and read back, so a re-invocation skips its rows); the summary and the extrapolation are
rewritten whole.  Every file starts with a ``# header`` line, then the column names
(docs/usage.md, "`sample`: static ensembles"); the per-seed file has a second line
``# case: {...}``, the JSON record of every option that defines its rows (``sample`` refuses to
add rows of other options).  Before rows are appended the file is checked: a last line cut by an
interruption is set aside in ``samples.csv.partial<k>`` (:func:`repair_samples`), and
:func:`append_sample` never writes onto a line without its line end.

This module holds the sweep (:func:`scaled_counts`), the solves (:class:`StaticSampler`), the
theories, statistics and fit (:func:`summarise`, :func:`extrapolate`), the point-force settling
speed of the box's lowest density modes (:func:`low_mode_oseen_sum`), and the files.
"""

from dataclasses import dataclass
import json
import math
import os

import numpy as np

from pyrmb.analysis.observables import batchelor, hayakawa_ichiki, richardson_zaki
from pyrmb.option_text import parse_integer, parse_real

__all__ = [
    "SampleRow",
    "scaled_counts",
    "StaticSampler",
    "RZ_EXPONENT",
    "FINITE_BOX_COEFFICIENT",
    "finite_box_shift",
    "theory_columns",
    "low_mode_oseen_sum",
    "summarise",
    "fit_line",
    "extrapolate",
    "SAMPLE_FIELDS",
    "SUMMARY_FIELDS",
    "EXTRAPOLATION_FIELDS",
    "CASE_PREFIX",
    "write_table",
    "SampleFile",
    "read_sample_file",
    "read_samples",
    "repair_samples",
    "append_sample",
]

#: Richardson-Zaki exponents fitted by the paper (docs/validation.md): shape kind -> n.
RZ_EXPONENT = {"sphere": 5.9, "cube": 6.2}
#: Finite-box coefficient c of U_N = U_inf - c U_St (phi/N)^(1/3) (Phillips, Brady & Bossis
#: 1988; Ladd 1990; docs/validation.md).  c (phi/N)^(1/3) = 2.837 R/L for spheres: Hasimoto's
#: first-order correction of one body in a periodic box.
FINITE_BOX_COEFFICIENT = 1.76

#: Columns of the per-seed file (one row per finished configuration).
SAMPLE_FIELDS = (
    "phi",
    "M",
    "seed",
    "L",
    "U0",
    "U_St",
    "U_sed",
    "U_over_U0",
    "U_over_USt",
    "iterations",
    "residual",
    "seconds",
)
#: Columns of SAMPLE_FIELDS that hold integers.
INTEGER_FIELDS = ("M", "seed", "iterations")
#: Start of the per-seed file's second line: the JSON record of every option that defines its rows.
CASE_PREFIX = "# case: "
#: Suffix of the file that keeps a cut last line (``samples.csv.partial1``), as the runs' files.
PARTIAL = ".partial"
#: Columns of the per-(phi, M) summary.
SUMMARY_FIELDS = (
    "phi",
    "M",
    "seeds",
    "U_over_U0",
    "U_over_U0_err",
    "U_over_USt",
    "U_over_USt_err",
    "U0_over_USt",
    "batchelor",
    "hayakawa_ichiki",
    "richardson_zaki",
    "batchelor_box",
    "hayakawa_ichiki_box",
    "finite_box_shift",
)
#: Columns of the per-phi extrapolation to M -> infinity.
EXTRAPOLATION_FIELDS = (
    "phi",
    "M_values",
    "U_over_U0_inf",
    "U_over_U0_inf_err",
    "U_over_USt_inf",
    "U_over_USt_inf_err",
    "slope_USt",
    "slope_USt_err",
    "slope_theory",
    "batchelor",
    "hayakawa_ichiki",
    "richardson_zaki",
)


# ------------------------------------------------------------------------------ the sweep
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
        from pyrmb.bodies.packing import box_side

        return box_side(self.shapes, scaled_counts(self.counts, M), phi)

    def references(self, L):
        """(U0, U_St) of the first species: -u_z alone in the box of side L and in free space."""
        if L not in self._refs:
            from dataclasses import replace
            from pyrmb.dynamics.system import isolated_velocity

            shape = self.shapes[0]
            cfg = replace(self.config, ewald_tune=False, ewald_view=False)
            U, _ = isolated_velocity(cfg, shape, L, force=tuple(self.force))
            U_St = -float((shape.body_mobility[:3, :3] @ self.force)[2])
            self._refs[L] = (-float(U[2]), U_St)
        return self._refs[L]

    def configuration(self, phi, M, seed):
        """(Packing, L) of the Monte Carlo, exactly as `run` makes its initial state."""
        from pyrmb.dynamics.initial import hard_shape
        from pyrmb.bodies.packing import equilibrium_configuration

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
        from pyrmb.bodies.configuration import Configuration
        from pyrmb.dynamics.system import System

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


# ------------------------------------------------------------------------------ theories
def finite_box_shift(phi, M):
    """FINITE_BOX_COEFFICIENT (phi/M)^(1/3): U_inf/U_St - U_M/U_St of the finite box."""
    return FINITE_BOX_COEFFICIENT * (np.asarray(phi, dtype=float) / np.asarray(M, dtype=float)) ** (1 / 3)


def theory_columns(phi, kind):
    """The theory columns of the static table at phi.

    Batchelor, Hayakawa-Ichiki and Richardson-Zaki (exponent of `kind`, NaN for other kinds)
    at phi, all over U_St, infinite system -> dict.
    """
    n = RZ_EXPONENT.get(kind)
    return {
        "batchelor": float(batchelor(phi)),
        "hayakawa_ichiki": float(hayakawa_ichiki(phi)),
        "richardson_zaki": float(richardson_zaki(phi, n)) if n else float("nan"),
    }


# ------------------------------------------------------------------------------ low density modes
def low_mode_oseen_sum(q, L, n2_max=3):
    """Point-force (Oseen) settling speed of the lowest density modes of a periodic box, / U_St.

    X = (6 pi R / (M L^3)) sum_{0 < |n|^2 <= n2_max} (1 - k_z^2/k^2) / k^2 |rho_k|^2,
    k = 2 pi n / L, rho_k = sum_p exp(i k . q_p); R = 1 (lengths in units of R).  It is the mean
    over bodies of the far-field velocity, under unit forces along -z, carried by those modes
    (docs/numerics.md#the-saddle-system: the k = 0 mode is dropped).  q (M, 3), L box side -> float.
    """
    q = np.asarray(q, dtype=float)
    r = int(math.isqrt(int(n2_max)))
    g = np.arange(-r, r + 1)
    n = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    n2 = (n * n).sum(axis=1)
    n = n[(n2 > 0) & (n2 <= n2_max)]
    k = (2.0 * math.pi / L) * n
    k2 = (k * k).sum(axis=1)
    rho = np.exp(1j * (q @ k.T)).sum(axis=0)
    return float(6.0 * math.pi / (len(q) * L**3) * np.sum((1.0 - k[:, 2] ** 2 / k2) / k2 * np.abs(rho) ** 2))


# ------------------------------------------------------------------------------ statistics
def _mean_err(x):
    x = np.asarray(x, dtype=float)
    err = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else float("nan")
    return float(x.mean()), err


def summarise(rows, kind):
    """Means over seeds per (phi, M), with standard errors and theory columns.

    Per-(phi, M) means over seeds with standard errors and the theory columns -> list of dicts
    (keys SUMMARY_FIELDS), sorted by phi then M.  rows: dicts with keys SAMPLE_FIELDS.
    """
    groups = {}
    for r in rows:
        groups.setdefault((float(r["phi"]), int(r["M"])), []).append(r)
    out = []
    for (phi, M), rs in sorted(groups.items()):
        u0, e0 = _mean_err([r["U_over_U0"] for r in rs])
        us, es = _mean_err([r["U_over_USt"] for r in rs])
        th = theory_columns(phi, kind)
        shift = float(finite_box_shift(phi, M))
        out.append(
            dict(
                phi=phi,
                M=M,
                seeds=len(rs),
                U_over_U0=u0,
                U_over_U0_err=e0,
                U_over_USt=us,
                U_over_USt_err=es,
                U0_over_USt=float(np.mean([r["U0"] / r["U_St"] for r in rs])),
                batchelor_box=th["batchelor"] - shift,
                hayakawa_ichiki_box=th["hayakawa_ichiki"] - shift,
                finite_box_shift=shift,
                **th,
            )
        )
    return out


def fit_line(x, y, err=None):
    """Least-squares line y = a + b x -> (a, b, a_err, b_err).

    With errors (all finite and > 0) the points are weighted by 1/err^2 and the parameter errors
    are those of the covariance (X^T W X)^-1, scaled by max(1, sqrt(chi^2/dof)) when dof > 0;
    without, the errors come from the residual scatter (NaN when there are only two points).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 2 or np.unique(x).size < 2:
        raise ValueError(f"a line needs two distinct x values, got {x.tolist()}")
    weighted = err is not None and np.all(np.isfinite(err)) and np.all(np.asarray(err) > 0)
    w = 1.0 / np.asarray(err, dtype=float) ** 2 if weighted else np.ones_like(x)
    X = np.stack([np.ones_like(x), x], axis=1)
    A = X.T @ (w[:, None] * X)
    coef = np.linalg.solve(A, X.T @ (w * y))
    dof = x.size - 2
    chi2 = float(np.sum(w * (y - X @ coef) ** 2))
    cov = np.linalg.inv(A)
    if weighted:
        cov = cov * (max(1.0, chi2 / dof) if dof > 0 else 1.0)
    else:
        cov = cov * (chi2 / dof if dof > 0 else float("nan"))
    a, b = coef
    return float(a), float(b), float(math.sqrt(cov[0, 0])), float(math.sqrt(cov[1, 1]))


def extrapolate(summary, kind):
    """Extrapolate U_sed to the infinite system per phi.

    Per phi with at least two body numbers: the fit U(M) = U_inf + b M^(-1/3) of U/U0 and of
    U/U_St -> list of dicts (keys EXTRAPOLATION_FIELDS).
    """
    out = []
    for phi in sorted({s["phi"] for s in summary}):
        ss = [s for s in summary if s["phi"] == phi]
        if len({s["M"] for s in ss}) < 2:
            continue
        x = np.array([s["M"] for s in ss], dtype=float) ** (-1 / 3)
        a0, _, e0, _ = fit_line(x, [s["U_over_U0"] for s in ss], [s["U_over_U0_err"] for s in ss])
        a1, b1, e1, eb1 = fit_line(x, [s["U_over_USt"] for s in ss], [s["U_over_USt_err"] for s in ss])
        out.append(
            dict(
                phi=phi,
                M_values=" ".join(str(s["M"]) for s in ss),
                U_over_U0_inf=a0,
                U_over_U0_inf_err=e0,
                U_over_USt_inf=a1,
                U_over_USt_inf_err=e1,
                slope_USt=b1,
                slope_USt_err=eb1,
                slope_theory=-FINITE_BOX_COEFFICIENT * phi ** (1 / 3),
                **theory_columns(phi, kind),
            )
        )
    return out


# ------------------------------------------------------------------------------ files
def _fmt(v):
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.10g}"
    return str(v)


def write_table(path, fields, rows, header=""):
    """CSV with a '# header' line, the field names, then one line per row (dicts)."""
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        if header:
            fh.write(f"# {header}\n")
        fh.write(",".join(fields) + "\n")
        for r in rows:
            fh.write(",".join(_fmt(r[k]) for k in fields) + "\n")
    os.replace(tmp, path)


@dataclass
class SampleFile:
    """What a per-seed file holds, read without changing it (:func:`read_sample_file`).

    Attributes
    ----------
    header : str or None
        The first line without its ``# `` (None for a file without one).
    case : dict or None
        The options that define the rows (the ``# case:`` line, JSON); None when the file has no
        such line (an empty file, or one written before pyrmb recorded it).
    rows : list of dict
        The complete rows (keys ``SAMPLE_FIELDS``).
    columns : bool
        Whether the file holds its line of column names.
    complete : int
        Bytes up to the end of the last complete line.
    tail : bytes
        A last line cut short by an interruption (no line end): ``b""`` when there is none.
    """

    header: str | None
    case: dict | None
    rows: list
    columns: bool
    complete: int
    tail: bytes


def _row(path, lineno, line):
    """One row of a per-seed file as a dict; ValueError naming the file and line."""
    parts = line.split(",")
    if len(parts) != len(SAMPLE_FIELDS):
        raise ValueError(
            f"{path}:{lineno}: a row of {len(parts)} fields, {len(SAMPLE_FIELDS)} expected "
            f"({','.join(SAMPLE_FIELDS)}); repair or remove that line (nothing was changed)"
        )
    try:
        return {
            k: (parse_integer(v) if k in INTEGER_FIELDS else parse_real(v))
            for k, v in zip(SAMPLE_FIELDS, parts)
        }
    except ValueError as exc:
        raise ValueError(f"{path}:{lineno}: {exc} in a row; repair or remove that line (nothing was changed)")


def read_sample_file(path):
    """Read a per-seed file as it is, without changing it.

    Parameters
    ----------
    path : str
        The file (``samples.csv``).

    Returns
    -------
    SampleFile or None
        None if there is no file.

    Raises
    ------
    ValueError
        Naming the file (and line) for a file that is not a per-seed file of pyrmb: not text,
        other columns, or a complete row that is not 12 numbers.  A last line without its line
        end (cut by an interruption) is not an error: it is returned as ``tail``.
    """
    if not os.path.exists(path):
        return None
    with open(path, "rb") as fh:
        data = fh.read()
    cut = data.rfind(b"\n") + 1
    complete, tail = data[:cut], data[cut:]
    try:
        lines = complete.decode("utf-8").split("\n")[:-1]
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a pyrmb sample file (not UTF-8 text); nothing was changed") from None
    header = lines[0][2:] if lines and lines[0].startswith("# ") else None
    case, columns, rows = None, False, []
    for lineno, line in enumerate(lines, 1):
        if line.startswith(CASE_PREFIX) and not columns:
            try:
                case = json.loads(line[len(CASE_PREFIX) :])
            except json.JSONDecodeError:
                case = None
            if not isinstance(case, dict):
                raise ValueError(
                    f"{path}:{lineno}: the case record is not a JSON object; nothing was changed"
                )
        elif line.startswith("#"):
            continue
        elif not columns:
            if line.split(",") != list(SAMPLE_FIELDS):
                raise ValueError(
                    f"{path}:{lineno}: not a pyrmb sample file (expected the columns "
                    f"{','.join(SAMPLE_FIELDS)}); nothing was changed"
                )
            columns = True
        else:
            rows.append(_row(path, lineno, line))
    return SampleFile(header, case, rows, columns, len(complete), tail)


def read_samples(path):
    """(header, rows) of a per-seed file written by append_sample; (None, []) if absent.

    A last line cut short by an interruption is left out (it is recomputed); any other damage is
    a ValueError naming the file and line (:func:`read_sample_file`).
    """
    f = read_sample_file(path)
    return (None, []) if f is None else (f.header, f.rows)


def repair_samples(path, f):
    """Make a per-seed file safe to append to: set its cut last line aside, reset a file of no rows.

    Parameters
    ----------
    path : str
        The file.
    f : SampleFile
        What :func:`read_sample_file` read from it (the file unchanged since).

    Returns
    -------
    str or None
        The file ``<path>.partial<k>`` (smallest free k >= 1) that now holds the cut last line,
        or None if there was none.  A file without its column line (a header written, then an
        interruption) is emptied: its header is written again with the first row.
    """
    aside = None
    if f.tail:
        k = 1
        while True:
            aside = f"{path}{PARTIAL}{k}"
            try:
                fd = os.open(aside, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
                break
            except FileExistsError:
                k += 1
        with os.fdopen(fd, "wb") as fh:
            fh.write(f.tail)
            fh.flush()
            os.fsync(fh.fileno())
    if f.tail or not f.columns:
        with open(path, "r+b") as fh:
            fh.truncate(f.complete if f.columns else 0)
            fh.flush()
            os.fsync(fh.fileno())
    return aside


def append_sample(path, row, header, case=None):
    """Append one per-seed row (creating the file with its header, case record and columns).

    Parameters
    ----------
    path : str
    row : dict
        Keys ``SAMPLE_FIELDS``.
    header : str
        The first line (without ``# ``), written when the file is new or empty.
    case : dict, optional
        The options that define the rows, written as the ``# case:`` line of a new file.

    Raises
    ------
    ValueError
        If the file's last line has no line end (it was cut, or another process writes it):
        never appended onto (:func:`repair_samples` sets such a line aside first).
    """
    with open(path, "ab+") as fh:
        fh.seek(0, os.SEEK_END)
        new = fh.tell() == 0
        if not new:
            fh.seek(-1, os.SEEK_END)
            if fh.read(1) != b"\n":
                raise ValueError(
                    f"{path}: its last line has no line end (cut, or written by another process); "
                    "nothing was appended"
                )
        text = ""
        if new:
            text = f"# {header}\n"
            if case is not None:
                text += CASE_PREFIX + json.dumps(case, sort_keys=True) + "\n"
            text += ",".join(SAMPLE_FIELDS) + "\n"
        text += ",".join(_fmt(row[k]) for k in SAMPLE_FIELDS) + "\n"
        fh.write(text.encode("utf-8"))
        fh.flush()
        os.fsync(fh.fileno())
