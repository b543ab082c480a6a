"""Ensembles of runs (seeds) of one physical case: finding, grouping and pooling runs.

A run folder holds ``trajectory.h5``.  Runs of one case share the root attribute ``case``
(shapes, counts, phi and L); mixing cases in one ensemble is an error naming the attribute that
differs.  :func:`group_by_case` sorts many folders into ensembles for phi sweeps;
:mod:`pyrmb.analysis.case_analysis` analyses them.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from pyrmb.errors import UserError
from pyrmb.io import TRAJECTORY_NAME, RecordedTrajectory, read_trajectory

__all__ = [
    "Ensemble",
    "find_runs",
    "load_ensemble",
    "group_by_case",
    "check_same_case",
    "is_campaign",
    "campaign_ensembles",
    "pool_ensembles",
    "COMPARED_ATTRS",
]

#: Decimal digits to which the phi of two campaign folders' ensembles must agree to be pooled.
PHI_DIGITS = 9
#: (attribute, relative tolerance or None for exact equality) compared between runs of a case.
COMPARED_ATTRS = (
    ("case", None),
    ("n_bodies", None),
    ("species_names", None),
    ("mobility", None),
    ("phi", 1e-6),
    ("L", 1e-6),
    ("eta", 1e-6),
    ("gravity", 1e-6),
    ("U0", 1e-2),
)


def find_runs(paths) -> list[Path]:
    """The trajectory files of the given paths.

    Parameters
    ----------
    paths : iterable of str or os.PathLike
        Trajectory files, run folders with ``trajectory.h5``, or folders with run folders anywhere
        below them.

    Returns
    -------
    list of pathlib.Path

    Raises
    ------
    UserError
        For a path that is none of these.
    """
    out = []
    for p in map(Path, paths):
        if p.is_file():
            out.append(p)
        elif (p / TRAJECTORY_NAME).is_file():
            out.append(p / TRAJECTORY_NAME)
        elif p.is_dir():
            sub = sorted(p.rglob(TRAJECTORY_NAME))
            if not sub:
                raise UserError(f"{p}: no {TRAJECTORY_NAME} in it or below it")
            out.extend(sub)
        else:
            raise UserError(f"{p}: no such run folder or trajectory file")
    if not out:
        raise UserError("no run folders given")
    return out


def _species_counts(traj: RecordedTrajectory) -> tuple:
    """((species name, body count), ...) of a trajectory."""
    counts = np.bincount(traj.species, minlength=len(traj.shapes))
    return tuple(zip(traj.species_names, counts.tolist()))


def family_of(traj: RecordedTrajectory) -> str:
    """Composition label without phi: ``sphere42:125`` or ``sphere42:75+cube125:75``.

    A phi sweep is a family; the domain-size study compares families.

    Parameters
    ----------
    traj : pyrmb.io.RecordedTrajectory

    Returns
    -------
    str
    """
    return "+".join(f"{n}:{k}" for n, k in _species_counts(traj) if k > 0)


def _same(a, b, rtol) -> bool:
    """Equality of two attribute values, to the relative tolerance rtol (exact if None)."""
    if rtol is None:
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            return np.array_equal(np.asarray(a), np.asarray(b))
        return a == b
    return math.isclose(float(a), float(b), rel_tol=rtol, abs_tol=1e-300)


def check_same_case(trajs) -> None:
    """Check that runs are one case (the attributes of ``COMPARED_ATTRS`` agree).

    Parameters
    ----------
    trajs : sequence of pyrmb.io.RecordedTrajectory

    Raises
    ------
    UserError
        Naming the first attribute in which a run differs from the first run.
    """
    ref = trajs[0]
    for t in trajs[1:]:
        for name, rtol in COMPARED_ATTRS:
            a, b = ref.attrs.get(name), t.attrs.get(name)
            if a is None or b is None or not _same(a, b, rtol):
                raise UserError(
                    f"runs of different cases in one ensemble: attribute {name!r} is "
                    f"{a!r} in {ref.path} but {b!r} in {t.path}"
                )
        if not np.array_equal(np.bincount(ref.species), np.bincount(t.species)):
            raise UserError(
                f"runs of different cases in one ensemble: species counts differ "
                f"between {ref.path} and {t.path}"
            )


@dataclasses.dataclass(frozen=True)
class Ensemble:
    """Runs of one case (seeds).

    Parameters
    ----------
    runs : tuple of pyrmb.io.RecordedTrajectory
    """

    runs: tuple

    @property
    def first(self) -> RecordedTrajectory:
        """The first run."""
        return self.runs[0]

    @property
    def case(self) -> str:
        """The runs' ``case`` attribute."""
        return str(self.first.attrs["case"])

    @property
    def family(self) -> str:
        """Composition label of the runs (see :func:`family_of`)."""
        return family_of(self.first)

    @property
    def phi(self) -> float:
        """Volume fraction of the runs."""
        return float(self.first.attrs["phi"])

    @property
    def L(self) -> float:
        """Box side of the runs, in units of R."""
        return float(self.first.attrs["L"])

    @property
    def n_runs(self) -> int:
        """Number of runs."""
        return len(self.runs)


def load_ensemble(paths) -> Ensemble:
    """Load runs that must all be one case.

    Parameters
    ----------
    paths : iterable of str or os.PathLike
        As for :func:`find_runs`.

    Returns
    -------
    Ensemble
    """
    trajs = [read_trajectory(p) for p in find_runs(paths)]
    check_same_case(trajs)
    return Ensemble(tuple(trajs))


def group_by_case(paths) -> list[Ensemble]:
    """Load runs of possibly several cases (`paths` as for :func:`find_runs`).

    Returns
    -------
    list of Ensemble
        One per case, sorted by family and phi.
    """
    groups: dict[str, list] = {}
    for p in find_runs(paths):
        t = read_trajectory(p)
        groups.setdefault(str(t.attrs["case"]), []).append(t)
    ens = []
    for trajs in groups.values():
        check_same_case(trajs)
        ens.append(Ensemble(tuple(trajs)))
    return sorted(ens, key=lambda e: (e.family, e.phi, e.L))


def is_campaign(path) -> bool:
    """Whether a path is a campaign folder: it holds ``campaign.json`` (python -m pyrmb campaign)."""
    from pyrmb.cli.campaign.state import STATE_NAME

    return (Path(path) / STATE_NAME).is_file()


def campaign_ensembles(folder, include_unfinished: bool = False) -> tuple[list, str]:
    """The ensembles of a campaign folder.

    One ensemble per campaign case and volume fraction, over its seeds.  The runs are those of
    ``campaign.json``; only finished ones (status done) unless `include_unfinished`, which adds
    every other run that has a trajectory.

    Parameters
    ----------
    folder : str or os.PathLike
    include_unfinished : bool

    Returns
    -------
    ensembles : list of tuple
        (case name, Ensemble) pairs.
    summary : str
        One line on the runs used.
    """
    from pyrmb.cli.campaign.state import counts, load_state

    st = load_state(folder)
    groups: dict[tuple, list] = {}
    left_out = 0
    for r in st["runs"]:
        path = Path(folder) / r["folder"] / TRAJECTORY_NAME
        if r["status"] == "done" or (include_unfinished and path.is_file()):
            groups.setdefault((r["case"], float(r["phi"])), []).append(path)
        else:
            left_out += 1
    c = counts(st)
    note = (
        f"campaign {folder}: {len(st['runs'])} runs ({', '.join(f'{v} {k}' for k, v in c.items())}); "
        f"analysing {sum(map(len, groups.values()))} runs in {len(groups)} (case, phi) ensembles"
    )
    if left_out:
        note += f"; {left_out} unfinished run(s) left out" + (
            "" if include_unfinished else " (--include-unfinished adds those with a trajectory)"
        )
    if not groups:
        raise UserError(note.replace("analysing 0 runs in 0 (case, phi) ensembles", "no run to analyse"))
    out = []
    for (case, _), paths in sorted(groups.items()):
        trajs = [read_trajectory(p) for p in paths]
        check_same_case(trajs)
        out.append((case, Ensemble(tuple(trajs))))
    return out, note


def pool_ensembles(name: str, ensembles) -> Ensemble:
    """One ensemble of the runs of a campaign case at one phi, from one or more campaign folders.

    Parameters
    ----------
    name : str
        The campaign case (for the messages).
    ensembles : sequence of Ensemble
        Its ensembles at one phi, one per campaign folder.

    Returns
    -------
    Ensemble
        All their runs.

    Raises
    ------
    UserError
        Runs of different cases (:func:`check_same_case`), or one seed in two folders (the
        same initial configuration: not an independent run).
    """
    runs = tuple(t for e in ensembles for t in e.runs)
    if len(ensembles) > 1:
        check_same_case(runs)
    first: dict = {}
    for t in runs:
        seed = t.attrs.get("seed")
        if seed is None:
            continue
        if int(seed) in first:
            raise UserError(
                f"campaign case {name!r} at phi {float(t.attrs['phi']):g}: seed {int(seed)} is both "
                f"{first[int(seed)]} and {t.path}; one seed is one run (the same initial "
                "configuration), so pass only one of these campaign folders"
            )
        first[int(seed)] = t.path
    return Ensemble(runs)
