"""The one rule for option words and number lists (``campaign``, ``sample``, ``-rmb_shapes``).

Option words.  A word after an option name is that option's value unless it is itself an option
name, with PETSc's rule (``PetscOptionsValidKey``, which reads the command line of every run):
an option name starts with ``-`` (or ``--``) and a letter, and is not a number.  So ``-1,2``,
``-.5``, ``-1e3``, ``-inf`` and ``-nan,1`` are values; ``-info`` and ``-nanx`` are names.
:func:`is_option_name` is that rule (:func:`pyrmb.option_text.is_petsc_key`, which the
options-file readers use); ``campaign`` reads its command line and case files with it, so it
splits them as each run's PETSc does.

Number lists.  The seeds (``-rmb_campaign_seeds``, ``-rmb_sample_seeds``), the volume fractions
(``-rmb_campaign_phi``, ``-rmb_sample_phi``), the body numbers (``-rmb_sample_M``) and the counts
of ``-rmb_shapes`` are read item by item with the same two item parsers: :func:`parse_integer`
(decimal digits with an optional sign, nothing else: no ``1_000``, no ``1.0``) and
:func:`parse_real` (a decimal number such as ``0.1``, ``.5``, ``1e-3``; ``inf`` and ``nan`` are
read but refused where a finite value is needed).  A value given twice is a mistake of the user
and an error, never dropped silently; a seed is >= 0 (as ``-rmb_seed``).  The parsers raise
``ValueError`` with a message naming the offending item; the option layer
(``campaign/plan.py``, ``commands/sample.py``, ``shapes.parse_species``) puts the flag in front.
"""

from __future__ import annotations

import math
import re

from .option_text import is_petsc_key

__all__ = [
    "SEEDS_SYNTAX",
    "is_option_name",
    "is_value",
    "parse_integer",
    "parse_real",
    "parse_int_list",
    "parse_real_list",
    "parse_seeds",
    "parse_phi_list",
]

#: What a seed list may look like (the end of every seed error message).
SEEDS_SYNTAX = "a list 1,2,5 or an inclusive range first:last[:step] of integers >= 0"
#: The smallest seed (-rmb_seed is checked >= 0 too: pyrmb.options).
MIN_SEED = 0
_INTEGER = re.compile(r"^[-+]?[0-9]+$")  # ASCII digits only (Python's int() takes any)
_DECIMAL = re.compile(r"^[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$")
_NON_FINITE = re.compile(r"^[-+]?(inf|infinity|nan)$", re.IGNORECASE)


def is_option_name(word: str) -> bool:
    """Whether a command-line word is an option name (PETSc's rule), not a value.

    The rule is :func:`pyrmb.option_text.is_petsc_key` (``PetscOptionsValidKey``), which the
    readers of options files use too: one rule for every reader of option words.

    Parameters
    ----------
    word : str

    Returns
    -------
    bool
        True for ``-name`` and ``--name`` whose first character after the dashes is an ASCII
        letter, unless the word is a number C reads (``-inf``, ``-nan``); False for every other
        word, among them ``-1,2``, ``-.5``, ``-1e3``, ``-inf`` and ``-``.
    """
    return is_petsc_key(str(word))


def is_value(word: str) -> bool:
    """Whether a word following an option name is its value: ``not is_option_name(word)``."""
    return not is_option_name(word)


def parse_integer(word: str) -> int:
    """An integer item of a list: decimal digits with an optional sign (``7``, ``-1``, ``+3``).

    Parameters
    ----------
    word : str
        The item; white space around it is ignored.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        For anything else (``1.0``, ``1_000``, ``0x10``, ``''``, digits other than 0-9), naming
        the item.
    """
    w = str(word).strip()
    if not _INTEGER.match(w):
        raise ValueError(f"'{word}' is not an integer")
    return int(w)


def parse_real(word: str) -> float:
    """A real item of a list: a decimal number (``0.1``, ``-.5``, ``1e-3``), ``inf`` or ``nan``.

    Parameters
    ----------
    word : str
        The item; white space around it is ignored.

    Returns
    -------
    float
        Possibly not finite (callers refuse ``inf``/``nan`` where they need a finite value).

    Raises
    ------
    ValueError
        For anything else (``1_0``, ``0x1p3``, ``''``), naming the item.
    """
    w = str(word).strip()
    if not (_DECIMAL.match(w) or _NON_FINITE.match(w)):
        raise ValueError(f"'{word}' is not a number")
    return float(w)


def parse_int_list(text: str, minimum: int | None = None) -> list:
    """Integers separated by commas (``27,64,125``), each at least `minimum`, none twice.

    Parameters
    ----------
    text : str
    minimum : int or None
        The smallest value allowed (None: no bound).

    Returns
    -------
    list of int
        In the order given.

    Raises
    ------
    ValueError
        An item that is not an integer, below `minimum`, or given twice.
    """
    out = []
    for word in str(text).split(","):
        v = parse_integer(word)
        if minimum is not None and v < minimum:
            raise ValueError(f"{v} is out of range; every value must be >= {minimum}")
        if v in out:
            raise ValueError(f"{v} is given twice")
        out.append(v)
    return out


def parse_real_list(text: str) -> list:
    """Finite numbers separated by commas (``0.05,0.1``), in the order given.

    Raises
    ------
    ValueError
        An item that is not a number, or not finite.
    """
    out = []
    for word in str(text).split(","):
        v = parse_real(word)
        if not math.isfinite(v):
            raise ValueError(f"'{word}' is not a finite number")
        out.append(v)
    return out


def parse_seeds(text: str) -> list:
    """Parse a seed list: items separated by commas, each a seed or an inclusive range.

    Parameters
    ----------
    text : str
        ``"7"``, ``"1,2,5"``, ``"1:15"`` (inclusive), ``"1:15:2"`` (step 2) or a mixture such as
        ``"1:3,7"``.

    Returns
    -------
    list of int
        The seeds, sorted increasingly; every seed is >= 0.

    Raises
    ------
    ValueError
        An item that is not an integer or a range, an empty range (last < first, or a step
        <= 0), a negative seed, or a seed given twice.
    """
    out = []
    for part in str(text).split(","):
        bits = part.split(":")
        try:
            nums = [parse_integer(b) for b in bits]
        except ValueError:
            raise ValueError(f"'{part}' is malformed; give {SEEDS_SYNTAX}") from None
        if len(nums) == 1:
            seeds = nums
        elif len(nums) in (2, 3):
            step = nums[2] if len(nums) == 3 else 1
            if step <= 0 or nums[1] < nums[0]:
                raise ValueError(f"the range '{part}' is empty; give {SEEDS_SYNTAX}")
            seeds = list(range(nums[0], nums[1] + 1, step))
        else:
            raise ValueError(f"'{part}' is malformed; give {SEEDS_SYNTAX}")
        if min(seeds) < MIN_SEED:
            raise ValueError(
                f"'{part}' holds the negative seed {min(seeds)}; seeds are >= {MIN_SEED} "
                f"(as -rmb_seed): give {SEEDS_SYNTAX}"
            )
        for s in seeds:
            if s in out:
                raise ValueError(f"seed {s} is given twice")
            out.append(s)
    return sorted(out)


def parse_phi_list(text: str, phi_max: float) -> list:
    """Parse a list of volume fractions separated by commas (``"0.1,0.24"``).

    Parameters
    ----------
    text : str
        The numbers, separated by commas.
    phi_max : float
        The largest volume fraction allowed (``pyrmb.packing.PHI_MAX`` for the Monte Carlo).

    Returns
    -------
    list of float
        The volume fractions in the order given, each in (0, ``phi_max``].

    Raises
    ------
    ValueError
        An item that is not a number, a value outside (0, ``phi_max``] (or not finite), or a
        value given twice.
    """
    out = []
    for word in str(text).split(","):
        v = parse_real(word)
        if not (0 < v <= phi_max) or not math.isfinite(v):
            raise ValueError(f"{word} is out of range; allowed range is (0, {phi_max}]")
        if v in out:
            raise ValueError(f"{word} is given twice")
        out.append(v)
    return out
