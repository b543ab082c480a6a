"""Every citation of a docs/ page points at a heading that exists (docs/architecture.md).

Comments and docstrings cite ``docs/<page>.md#<anchor>``; the pages link to each other with
``[text](<page>.md#<anchor>)``.  An anchor is the GitHub slug of a heading, so renaming a heading
without the citations (or the reverse) fails here.
"""

import os
import re

import pytest

from conftest import ROOT

DOCS = os.path.join(ROOT, "docs")
#: Where citations live: the package, the tests, the options files and the README.
SOURCES = ("pyrmb", "tests", "solvers", "runs", "studies", "README.md", "docs")
CITATION = re.compile(r"docs/(\w+)\.md(?:#([\w-]+))?")
PAGE_LINK = re.compile(r"\]\((\w+)\.md(?:#([\w-]+))?\)")


def slug(heading):
    """GitHub's anchor of a markdown heading."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def headings():
    out = {}
    for name in os.listdir(DOCS):
        if name.endswith(".md"):
            with open(os.path.join(DOCS, name)) as fh:
                text = re.sub(r"```.*?```", "", fh.read(), flags=re.S)  # no '#' of code blocks
            out[name[:-3]] = {
                slug(line.lstrip("#")) for line in text.splitlines() if re.match(r"#{1,6} ", line)
            }
    return out


def source_files():
    for top in SOURCES:
        path = os.path.join(ROOT, top)
        if os.path.isfile(path):
            yield path
            continue
        for folder, dirs, names in os.walk(path):
            dirs[:] = [d for d in dirs if d not in ("__pycache__", "data")]
            for name in names:
                if name.endswith((".py", ".md", ".opts")):
                    yield os.path.join(folder, name)


def test_slug_rules():
    assert slug("Steric repulsion") == "steric-repulsion"
    assert (
        slug("`checkpoint.h5` (format `pyrmb-checkpoint`, version 1)")
        == "checkpointh5-format-pyrmb-checkpoint-version-1"
    )
    assert slug("The paper's results") == "the-papers-results"


@pytest.mark.parametrize("page", ["numerics", "validation", "architecture", "formats"])
def test_pages_exist(page):
    assert page in headings()


def test_every_cited_anchor_exists():
    have = headings()
    bad = []
    for path in source_files():
        with open(path) as fh:
            text = fh.read()
        links = [(m.group(1), m.group(2), m.start()) for m in CITATION.finditer(text)]
        if path.startswith(DOCS + os.sep):
            links += [(m.group(1), m.group(2), m.start()) for m in PAGE_LINK.finditer(text)]
        for page, anchor, pos in links:
            if page not in have or (anchor and anchor not in have[page]):
                line = text.count("\n", 0, pos) + 1
                bad.append(f"{os.path.relpath(path, ROOT)}:{line}: docs/{page}.md#{anchor or ''}")
    assert not bad, "citations of missing docs pages or headings:\n  " + "\n  ".join(bad)
