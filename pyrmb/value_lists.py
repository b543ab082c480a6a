"""The lists of seeds and volume fractions that the sweeps take (``campaign``, ``sample``).

One rule for both commands: a value given twice is a mistake of the user and an error, never
dropped silently.  The parsers raise ``ValueError`` with a message naming the offending item;
the option layer (``campaign/plan.py``, ``commands/sample.py``) puts the flag in front of it.
"""

from __future__ import annotations

import math

__all__ = ["parse_seeds", "parse_phi_list", "SEEDS_SYNTAX"]

#: What a seed list may look like (the end of every seed error message).
SEEDS_SYNTAX = "a list 1,2,5 or an inclusive range first:last[:step] of integers >= 0"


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
            nums = [int(b) for b in bits]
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
        if min(seeds) < 0:
            raise ValueError("seeds must be >= 0")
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
        try:
            v = float(word)
        except ValueError:
            raise ValueError(f"'{word}' is not a number") from None
        if not (0 < v <= phi_max) or not math.isfinite(v):
            raise ValueError(f"{word} is out of range; allowed range is (0, {phi_max}]")
        if v in out:
            raise ValueError(f"{word} is given twice")
        out.append(v)
    return out
