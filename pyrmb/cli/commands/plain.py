"""Commands that need no PETSc: analyze and plot read trajectories only."""


def main(command, argv):
    """Run ``analyze`` or ``plot``.

    Parameters
    ----------
    command : {'analyze', 'plot'}
    argv : list of str
        The arguments after the command.

    Returns
    -------
    int
        The exit status.
    """
    from pyrmb.analysis import cli

    return {"analyze": cli.main_analyze, "plot": cli.main_plot}[command](argv)
