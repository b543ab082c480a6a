"""One rule for option words: every reader of option text reads ``-x -inf`` alike, as PETSc does.

docs/usage.md#options: a word is an option name when PETSc's PetscOptionsValidKey says so
(``option_text.is_petsc_key``); ``-inf``, ``-1,2`` and ``-.5`` are values.  The readers are the
run's recorded options string, options files (presets, run definitions, campaign case files)
and the campaign's command line; each must give the pairs PETSc itself reads.
"""

from petsc4py import PETSc

from pyrmb.cli.campaign import plan
from pyrmb.option_text import parse_options_string, read_options_file
from pyrmb.solve.presets import read_preset

#: (name, value or None): values that look like flags, and flags.
PAIRS = [
    ("wordtest_x", "-inf"),
    ("wordtest_y", "-1,2"),
    ("wordtest_z", None),
    ("wordtest_w", "-.5"),
    ("wordtest_v", "-nan"),
    ("wordtest_u", None),
]
EXPECTED = {k: ("" if v is None else v) for k, v in PAIRS}


def words():
    out = []
    for k, v in PAIRS:
        out += [f"-{k}"] + ([] if v is None else [v])
    return out


def options_file(tmp_path):
    path = tmp_path / "words.opts"
    path.write_text("".join(f"-{k}{'' if v is None else ' ' + v}\n" for k, v in PAIRS))
    return str(path)


def test_petsc_reads_the_words_so():
    opts = PETSc.Options()
    opts.insertString(" ".join(words()))
    try:
        got = {k: (v or "") for k, v in opts.getAll().items() if k.startswith("wordtest_")}
    finally:
        for k, _ in PAIRS:
            opts.delValue(k)
    assert got == EXPECTED


def test_every_reader_reads_them_as_petsc(tmp_path):
    path = options_file(tmp_path)
    assert parse_options_string(" ".join(words())) == EXPECTED
    assert {k[1:]: (v or "") for _, k, v in read_options_file(path)} == EXPECTED
    assert dict(read_preset(path)) == EXPECTED
    assert {k: (v or "") for k, v in plan.parse_options(words())} == EXPECTED
    assert {k: (v or "") for k, v in plan.read_options_file(path)} == EXPECTED
