"""Analysis of pyrmb trajectories: the observables of the paper, ensembles and figures.

Reads only HDF5 files (``pyrmb.io``) with numpy; never imports the solver or petsc4py, so it
runs anywhere h5py and matplotlib are installed (``python -m pyrmb analyze``/``plot``).

Modules: ``observables`` (numerics on arrays; re-exports ``averaging``, ``pair_statistics`` and
``settling_laws``), ``ensemble`` (the runs of one case), ``case_analysis`` (the analysis of a case, phi sweeps),
``plots`` (one function per figure of the paper; ``figure_style``, ``panels``,
``mixture_figures``, ``validation_figures`` and ``overview`` draw them), ``snapshot`` (pictures
of the bodies), ``paper_figures`` (every figure of the paper at once, ``plot --paper``),
``cli`` (the commands; ``tables`` the table and CSV files of ``analyze``, ``curve`` its
``--curve`` table of the paper's curves), ``synthetic`` (trajectories with known answers, for
tests and benchmarks).
"""

from pyrmb.analysis.case_analysis import CaseResult, analyze_ensemble, analyze_folders, sweep_table
from pyrmb.analysis.ensemble import Ensemble, group_by_case, load_ensemble

__all__ = [
    "summary",
    "CaseResult",
    "Ensemble",
    "analyze_ensemble",
    "analyze_folders",
    "group_by_case",
    "load_ensemble",
    "sweep_table",
]


def summary(*paths) -> str:
    """The analysis table of runs or campaign folders (what ``python -m pyrmb analyze`` prints).

    Parameters
    ----------
    *paths : str or os.PathLike
        Run folders, trajectories or campaign folders.

    Returns
    -------
    str
        One row per case: U_sed/U0, the velocity fluctuations, Gamma, N_Uz, ... with their
        standard errors, after the MSER transient (docs/formats.md#analysis-definitions).
    """
    from pyrmb.analysis.tables import format_table

    return format_table(analyze_folders([str(p) for p in paths]))
