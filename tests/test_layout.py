"""The package layout (docs/architecture.md#layers): imports go down the layers, no circle.

Read from the source with ``ast`` (nothing is imported): the module-level imports of every
module of ``pyrmb``, including those under ``if`` and ``try`` at module level.  Imports inside
functions are deferred on purpose (PETSc initialisation, optional h5py) and are not counted.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pyrmb"

#: The layers of docs/architecture.md#layers, lowest first: a module may import from its own
#: layer and the layers below.  Keys are module or package names under ``pyrmb``; the longest
#: key that prefixes a module's name gives its layer.  ``mobility.rpy`` is the RPY tensor
#: itself, below the body models that carry their free-space self-mobility.
LAYERS = {
    "errors": 0,
    "log": 0,
    "reference_values": 0,
    "option_text": 0,
    "mobility.rpy": 1,
    "bodies": 2,
    "mobility": 3,
    "solve": 4,
    "options": 5,
    "io": 6,
    "dynamics": 7,
    "memory": 8,
    "analysis": 8,
    "experiments": 9,
    "api": 10,
    "cli": 11,
    "__main__": 12,
}
#: At most this many modules at the top of the package (issue of the house: about 10).
MAX_TOP_LEVEL = 10


def _modules():
    mods = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(("pyrmb",) + parts)] = path
    return mods


def _imports(path, mods):
    """The pyrmb modules that ``path`` imports at module level."""
    tree = ast.parse(path.read_text())
    out = set()
    nodes = []
    for node in tree.body:
        nodes += list(ast.walk(node)) if isinstance(node, (ast.If, ast.Try)) else [node]
    for n in nodes:
        if isinstance(n, ast.Import):
            out |= {a.name for a in n.names if a.name.startswith("pyrmb.")}
        elif isinstance(n, ast.ImportFrom) and n.level == 0 and (n.module or "").startswith("pyrmb"):
            for a in n.names:
                full = f"{n.module}.{a.name}"
                out.add(full if full in mods else n.module)
    return {m for m in out if m in mods}


def _layer(module):
    name = module[len("pyrmb.") :]
    keys = [k for k in LAYERS if name == k or name.startswith(k + ".")]
    assert keys, f"{module} is in no layer of docs/architecture.md#layers"
    return LAYERS[max(keys, key=len)]


MODULES = _modules()
GRAPH = {m: _imports(p, MODULES) - {m} for m, p in MODULES.items() if m != "pyrmb"}


def test_imports_go_down_the_layers():
    up = {m: sorted(d for d in ds if d != "pyrmb" and _layer(d) > _layer(m)) for m, ds in GRAPH.items()}
    up = {m: ds for m, ds in up.items() if ds}
    assert not up, f"modules importing from higher layers (docs/architecture.md#layers): {up}"


def test_no_import_circle():
    state, circles = {}, []

    def visit(m, stack):
        state[m] = "open"
        for d in GRAPH.get(m, ()):
            if state.get(d) == "open":
                circles.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = "done"

    for m in GRAPH:
        if m not in state:
            visit(m, [m])
    assert not circles, f"import circles: {circles}"


def test_few_modules_at_the_top():
    top = [p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py"]
    assert len(top) <= MAX_TOP_LEVEL, sorted(top)
