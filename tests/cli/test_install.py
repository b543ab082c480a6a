"""A non-editable install finds the solver presets and run definitions as package data.

The source tree is copied (symbolic links kept, as git checks them out), installed with
``pip install --no-deps --no-build-isolation --target DIR`` and imported from DIR in a process
that runs outside the source tree, so only the installed copy can answer
(docs/architecture.md#package-data).
"""

import os
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT, child_env

#: What a wheel is built from: the package and the files setup.cfg reads.
SOURCES = ("setup.cfg", "pyproject.toml", "README.md", "pyrmb", "solvers", "runs")

PROBE = r"""
import json, os, sys
import pyrmb, pyrmb.solve.presets as p
print(json.dumps({
    "package": os.path.realpath(pyrmb.__file__),
    "body_block": os.path.realpath(p.resolve("body_block")),
    "presets": sorted(os.path.basename(x) for x in p.list_presets()),
    "demo": os.path.realpath(p.run_definition("demo")),
    "runs": sorted(os.listdir(p.runs_dir())),
    "links": [os.path.islink(d) for d in (p.solvers_dir(), p.runs_dir())],
    "preset_text": open(p.resolve("body_block.opts")).read(),
}))
"""


def _ignore(folder, names):
    return [
        n
        for n in names
        if n in ("__pycache__", "build") or n.endswith((".nbi", ".nbc", ".pyc")) or n.endswith(".egg-info")
    ]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    src = tmp_path_factory.mktemp("src")
    for name in SOURCES:
        path = os.path.join(ROOT, name)
        if os.path.isdir(path):
            shutil.copytree(path, src / name, symlinks=True, ignore=_ignore)
        else:
            shutil.copy2(path, src / name)
    target = tmp_path_factory.mktemp("site")
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "install",
        "-q",
        "--no-deps",
        "--no-build-isolation",
        "--no-index",
        "--target",
        str(target),
        str(src),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=str(src))
    assert proc.returncode == 0, f"{' '.join(cmd)}:\n{proc.stdout}\n{proc.stderr}"
    return target


def test_installed_package_finds_presets_by_name(installed, tmp_path):
    import json

    env = child_env(PYTHONPATH=str(installed))
    proc = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=str(tmp_path), env=env, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    site = os.path.realpath(installed)
    # the installed copy answered, not the source tree
    for key in ("package", "body_block", "demo"):
        assert got[key].startswith(site + os.sep), (key, got[key])
    # the files are real copies (no links back to the source tree), all of them shipped
    assert got["links"] == [False, False]
    assert got["presets"] == sorted(
        n for n in os.listdir(os.path.join(ROOT, "solvers")) if n.endswith(".opts")
    )
    assert got["runs"] == sorted(n for n in os.listdir(os.path.join(ROOT, "runs")) if n.endswith(".opts"))
    with open(os.path.join(ROOT, "solvers", "body_block.opts")) as fh:
        assert got["preset_text"] == fh.read()


def test_source_tree_package_data_is_the_top_level_folders():
    """One source of truth: pyrmb/data/{solvers,runs} are links to the top-level folders."""
    from pyrmb.solve import presets

    for kind, folder in (("solvers", presets.solvers_dir()), ("runs", presets.runs_dir())):
        link = os.path.join(ROOT, "pyrmb", "data", kind)
        assert os.path.islink(link), link
        assert os.path.realpath(link) == os.path.realpath(os.path.join(ROOT, kind))
        assert os.path.realpath(folder) == os.path.realpath(os.path.join(ROOT, kind))
