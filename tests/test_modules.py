"""Module size: every module of the package is small enough to read in one sitting.

docs/conventions.md: at most MAX_MODULE_LINES lines per module, with one exception that numba's
cache forces (kernels that share njit helpers share a file).
"""

from pathlib import Path

import pyrmb

#: The largest module, in lines (docs/conventions.md).
MAX_MODULE_LINES = 400
#: Modules allowed to be longer, with the reason in docs/conventions.md.
EXCEPTIONS = {"packing/kernels.py"}


def test_every_module_is_at_most_max_lines():
    root = Path(pyrmb.__file__).parent
    sizes = {str(p.relative_to(root)): len(p.read_text().splitlines()) for p in sorted(root.rglob("*.py"))}
    assert len(sizes) > 50, sizes
    long = {m: n for m, n in sizes.items() if n > MAX_MODULE_LINES and m not in EXCEPTIONS}
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"
