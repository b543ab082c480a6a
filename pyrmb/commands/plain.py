"""Commands that need no PETSc: analyze and plot read trajectories only."""


def main(command, argv):
    from ..analysis import cli
    return {"analyze": cli.main_analyze, "plot": cli.main_plot}[command](argv)
