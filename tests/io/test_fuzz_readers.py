"""Fuzz the input readers: random bytes and random edits of valid files (hypothesis).

Each reader the command line calls gets random bytes and valid files with a few random edits
(a line or a word deleted, duplicated or replaced, garbage bytes inserted, the file cut short).
It must either read the file correctly (nothing dropped: checked against the file's own lines)
or raise the project's input error, UserError, with a one-line message naming the file; never
another exception (a traceback for the user).

Readers: options files (``options_file_problem`` before PETSc starts, with PETSc's own reading
as the reference for what a correct read is; the solver presets; the campaign's case files),
vertex files (``read_vertex_file``, with the body's mobility factors), configuration files
(``read_configuration``) and ``campaign.json`` (``campaign.state.load_state``).

The examples are drawn from a fixed seed (the suite is repeatable) and bounded: about 60 per
reader, a few seconds in all.  PYRMB_FUZZ_EXAMPLES=N draws N per reader from a random seed.
"""

import json
import os
import re

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pyrmb.cli.campaign import plan as campaign_plan
from pyrmb.cli.campaign import state as campaign_state
from pyrmb.bodies.configuration import read_configuration
from pyrmb.errors import UserError
from pyrmb.option_text import options_file_problem, read_options_file
from pyrmb.solve.presets import read_preset
from pyrmb.bodies.quaternion import NORM_TOLERANCE
from pyrmb.bodies.shapes import BUILTIN_SHAPES, load_shape, read_vertex_file

#: Examples per reader (PYRMB_FUZZ_EXAMPLES overrides it and draws from a random seed).
EXAMPLES = int(os.environ.get("PYRMB_FUZZ_EXAMPLES", "60"))
FUZZ = settings(
    max_examples=EXAMPLES,
    derandomize="PYRMB_FUZZ_EXAMPLES" not in os.environ,
    deadline=2000,  # ms per example: a reader that hangs fails
    database=None,  # no .hypothesis folder in the source tree
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

#: A valid options file: comments, flags, negative numbers, a vector, an alias.
OPTIONS_TEXT = """# a run definition
-rmb_shapes sphere42:8,cube125:2
-rmb_phi 0.1   # trailing comment
\t-rmb_force 0,0,-1
-rmb_quiet
alias -mob_rtol -mob_ksp_rtol
-mob_ksp_rtol 1e-6
-dyn_ts_adapt_dt_min -1e-3

-mob_pc_type python
-mob_pc_python_type pyrmb.solve.preconditioners.PairDeflationPC
"""
#: Words an edit may put in place of a word: values, names, comment and quote characters,
#: numbers C and Python read differently, control and non-ASCII characters.
WORDS = [
    "0.1",
    "-1",
    "-1e-3",
    "1e400",
    "1e-320",
    "nan",
    "-inf",
    "-infx",
    "inf",
    "-nan(1)",
    "--x",
    "-",
    "#",
    '"',
    "'",
    "x",
    "-rmb_phi",
    "-mob_ksp_rtol",
    "alias",
    "42",
    "0",
    "-0",
    "4.0",
    "1_0",
    "\u0661\u0662",
    "\t",
    "\r",
    "\x00",
    "\x0b",
    "\u00e9",
    "\u2028",
    "\u00a0",
    "sphere42",
    "nowhere.vertex",
]
EDITS = (
    "delete line",
    "duplicate line",
    "copy line",
    "replace line",
    "delete word",
    "duplicate word",
    "replace word",
)


@st.composite
def edited(draw, text):
    """`text` with 0-3 random edits of its lines and words, then maybe bytes inserted or cut."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(EDITS))
        if not lines:
            lines = [""]
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "delete line":
            del lines[i]
        elif kind == "duplicate line":
            lines.insert(draw(st.integers(0, len(lines))), lines[i])
        elif kind == "copy line":  # over another line: the count stays, a position repeats
            lines[draw(st.integers(0, len(lines) - 1))] = lines[i]
        elif kind == "replace line":
            lines[i] = draw(st.text(max_size=30))
        else:
            words = lines[i].split(" ")
            j = draw(st.integers(0, len(words) - 1))
            if kind == "delete word":
                del words[j]
            elif kind == "duplicate word":
                words.insert(draw(st.integers(0, len(words))), words[j])
            else:
                words[j] = draw(st.one_of(st.sampled_from(WORDS), st.text(max_size=8)))
            lines[i] = " ".join(words)
    blob = "\n".join(lines).encode()
    if draw(st.integers(0, 3)) == 0:
        at = draw(st.integers(0, len(blob)))
        blob = blob[:at] + draw(st.binary(min_size=1, max_size=8)) + blob[at:]
    if draw(st.integers(0, 3)) == 0:
        blob = blob[: draw(st.integers(0, len(blob)))]
    return blob


def inputs(text):
    """Random bytes (one time in four), or `text` edited."""
    return st.one_of(st.binary(max_size=300), edited(text), edited(text), edited(text))


def assert_input_error(exc, path):
    """A UserError on one line that names the file."""
    assert isinstance(exc, UserError), f"{type(exc).__name__}: {exc}"
    message = str(exc)
    assert message and "\n" not in message, repr(message)
    assert os.path.basename(path) in message, message


def reads(fn, path, name=None):
    """fn(path), or None if it raised an input error (checked by assert_input_error).

    The outcome is counted as a hypothesis event (``--hypothesis-show-statistics``).
    """
    name = name or fn.__name__
    try:
        out = fn(path)
    except Exception as exc:  # noqa: BLE001 - anything but a UserError fails here
        assert_input_error(exc, path)
        event(f"{name}: refused")
        return None
    event(f"{name}: read")
    return out


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def petsc_reading(path):
    """The options PETSc itself reads from the file ({lower-case name: value}), or None if it refuses."""
    from petsc4py import PETSc

    opts = PETSc.Options().create()
    PETSc.Sys.pushErrorHandler("ignore")  # no error dump on stderr for the refused files
    try:
        opts.insertString(f"-options_file {path}")
        return {k.lower(): v for k, v in opts.getAll().items()}
    except PETSc.Error:
        return None
    finally:
        PETSc.Sys.popErrorHandler()
        opts.destroy()


@FUZZ
@given(data=st.data())
def test_options_file_readers(folder, data):
    path = str(folder / "case.opts")
    with open(path, "wb") as fh:
        fh.write(data.draw(inputs(OPTIONS_TEXT)))
    entries = reads(read_options_file, path)
    problem = options_file_problem(["-options_file", path])
    if entries is None:
        assert problem and "\n" not in problem and "case.opts" in problem, problem
    else:
        # a correct read: what PETSc itself reads from the file, option by option
        assert problem is None, problem
        ours = {key[1:].lower(): value for _, key, value in entries}
        assert petsc_reading(path) == ours
    # the solver presets and the campaign's case files: a read or one clean line
    if reads(read_preset, path) is not None:
        assert entries is not None
    reads(campaign_plan.read_options_file, path)


def test_options_reader_agrees_with_petsc_on_the_valid_file(folder):
    path = folder / "valid.opts"
    path.write_text(OPTIONS_TEXT)
    entries = read_options_file(str(path))
    assert petsc_reading(str(path)) == {key[1:].lower(): value for _, key, value in entries}
    assert len(entries) == 8  # every option line, the alias aside


def sphere_vertex_text():
    """sphere42 as a vertex file, with the blob spacing s = 2a in the header and a comment."""
    s = load_shape("sphere42")
    rows = "\n".join(" ".join(repr(float(x)) for x in r) for r in s.r_ref)
    return f"# sphere42\n{s.n_blobs} {2 * s.a!r}\n{rows}\n"


VERTEX_TEXT = sphere_vertex_text()


def vertex_lines(text):
    """[(line number, words)] of the non-blank lines of a vertex file, comments removed."""
    out = [(k, ln.split("#")[0].split()) for k, ln in enumerate(text.splitlines(), 1)]
    return [(k, w) for k, w in out if w]


@FUZZ
@given(data=st.data())
def test_vertex_file_reader(folder, data):
    path = str(folder / "ball.vertex")
    blob = data.draw(inputs(VERTEX_TEXT))
    with open(path, "wb") as fh:
        fh.write(blob)
    shape = reads(read_vertex_file, path)
    if shape is None:
        return
    # a correct read: the header's count, every blob line, none dropped, none at one position
    lines = vertex_lines(blob.decode())
    n = int(lines[0][1][0])
    assert shape.n_blobs == n == len(lines) - 1
    r = np.array([[float(x) for x in words] for _, words in lines[1:]])
    assert np.allclose(shape.r_ref, r - r.mean(axis=0), rtol=1e-12, atol=0)
    d = np.linalg.norm(shape.r_ref[:, None] - shape.r_ref[None], axis=-1)
    assert np.all(d[~np.eye(n, dtype=bool)] > 0)
    assert np.isfinite(shape.a) and shape.a > 0
    factors = reads(lambda _: shape.factors, path, "Shape.factors")
    if factors is not None:
        assert all(np.all(np.isfinite(m)) for m in factors.values())


CONFIG_TEXT = """# shape x y z qw qx qy qz [fx fy fz tx ty tz]
sphere42 0 0 0 1 0 0 0
cube125 3 0 0 0.7071067811865476 0.7071067811865476 0 0
ball.vertex 0 3 0 1 0 0 0   # a vertex file beside the configuration
sphere42 0 0 3 1 0 0 0 0 0 -1 0 0 0.5
"""


@FUZZ
@given(data=st.data(), suffix=st.sampled_from([".txt", ".txt", ".txt", ".h5"]))
def test_configuration_reader(folder, data, suffix):
    (folder / "ball.vertex").write_text(VERTEX_TEXT)
    path = str(folder / f"cfg{suffix}")
    blob = data.draw(inputs(CONFIG_TEXT) if suffix == ".txt" else st.binary(max_size=300))
    with open(path, "wb") as fh:
        fh.write(blob)
    conf = reads(read_configuration, path)
    if conf is None:
        return
    # a correct read: one body per non-blank line, its numbers as written, nothing dropped
    text = blob.decode()
    lines = text.splitlines()
    body_lines = [ln for ln in lines if ln.split("#")[0].split()]
    assert conf.n_bodies == len(body_lines) == len(conf.where)
    for i, where in enumerate(conf.where):
        k = int(where.rsplit(":", 1)[1])
        words = lines[k - 1].split("#")[0].split()
        assert len(words) in (8, 14)
        nums = np.array([float(w) for w in words[1:]])
        assert np.all(np.isfinite(nums))
        assert np.array_equal(conf.q[i], nums[:3])
        t = nums[3:7]
        assert abs(np.linalg.norm(t) - 1) <= NORM_TOLERANCE
        assert np.allclose(conf.theta[i], t / np.linalg.norm(t), rtol=0, atol=1e-12)
        shape = conf.shapes[conf.species[i]]
        assert shape.name == (words[0] if words[0] in BUILTIN_SHAPES else os.path.splitext(words[0])[0])
        loads = np.zeros(6) if conf.loads is None else conf.loads[i]
        assert np.array_equal(loads, nums[7:] if len(nums) == 13 else np.zeros(6))


@pytest.fixture(scope="module")
def campaign_json(tmp_path_factory):
    """The campaign.json that the campaign command writes for 2 phi x 2 seeds of one case."""
    d = tmp_path_factory.mktemp("campaign")
    case = d / "spheres.opts"
    case.write_text("-rmb_shapes sphere42:8\n-rmb_steps 4\n-rmb_ewald_tol 1e-3\n")
    argv = [str(case), "-rmb_campaign_phi", "0.1,0.2", "-rmb_campaign_seeds", "1:2", "-rmb_output", str(d)]
    inv = campaign_plan.parse_command_line(argv)
    st_ = campaign_state.new_state(campaign_plan.build_plan(inv), inv.settings, argv)
    campaign_state.save_state(d, st_)
    return (d / campaign_state.STATE_NAME).read_text()


#: campaign.json broken into JSON words: strings, numbers, literals, punctuation.
_JSON_WORD = re.compile(r'"(?:[^"\\]|\\.)*"|-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?|true|false|null|[{}\[\]:,]')


@FUZZ
@given(data=st.data())
def test_campaign_json_reader(folder, campaign_json, data):
    d = folder / "campaign"
    d.mkdir(exist_ok=True)
    path = d / campaign_state.STATE_NAME
    # one word per line, so that the line and word edits act on JSON values and punctuation
    words = " ".join(_JSON_WORD.findall(campaign_json))
    text = data.draw(st.one_of(st.just(campaign_json), st.just(words.replace(" ", "\n")), st.just(words)))
    path.write_bytes(data.draw(inputs(text)))
    state = reads(lambda _: campaign_state.load_state(d), str(path), "load_state")
    if state is not None:
        assert state == json.loads(path.read_text())


def test_the_valid_files_are_read(folder, campaign_json):
    """The unedited files are read in full (the fuzz starts from valid input)."""
    (folder / "ball.vertex").write_text(VERTEX_TEXT)
    (folder / "valid.txt").write_text(CONFIG_TEXT)
    assert read_vertex_file(str(folder / "ball.vertex")).n_blobs == 42
    conf = read_configuration(str(folder / "valid.txt"))
    assert conf.n_bodies == 4 and [s.name for s in conf.shapes] == ["sphere42", "cube125", "ball"]
    d = folder / "valid_campaign"
    d.mkdir()
    (d / campaign_state.STATE_NAME).write_text(campaign_json)
    assert len(campaign_state.load_state(d)["runs"]) == 4
