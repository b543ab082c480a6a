"""Every citation of a docs/ page points at a heading that exists (docs/architecture.md).

Comments and docstrings cite ``docs/<page>.md#<anchor>``; the pages link to each other with
``[text](<page>.md#<anchor>)``.  An anchor is the GitHub slug of a heading, so renaming a heading
without the citations (or the reverse) fails here.  The README is the front door (at most
README_MAX_LINES lines, the manual is in docs/), and every relative link of the README and of the
pages resolves to a file and, with an anchor, to a heading of it.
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
#: A markdown link ``[text](target)``, the target without white space.
MD_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
README = os.path.join(ROOT, "README.md")
#: The README is a front door: set-up, a first run, the commands, the files, a map of docs/.
README_MAX_LINES = 300


def slug(heading):
    """GitHub's anchor of a markdown heading."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def page_headings(path):
    """The anchors (GitHub slugs) of the headings of one markdown file."""
    with open(path) as fh:
        text = re.sub(r"```.*?```", "", fh.read(), flags=re.S)  # no '#' of code blocks
    return {slug(line.lstrip("#")) for line in text.splitlines() if re.match(r"#{1,6} ", line)}


def headings():
    return {
        name[:-3]: page_headings(os.path.join(DOCS, name))
        for name in os.listdir(DOCS)
        if name.endswith(".md")
    }


def markdown_pages():
    """The README and every page of docs/."""
    yield README
    for name in sorted(os.listdir(DOCS)):
        if name.endswith(".md"):
            yield os.path.join(DOCS, name)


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


@pytest.mark.parametrize(
    "page",
    [
        "numerics",
        "validation",
        "architecture",
        "formats",
        "usage",
        "campaigns",
        "performance",
        "reproduction",
    ],
)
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


def test_readme_is_a_front_door():
    with open(README) as fh:
        n = len(fh.read().splitlines())
    assert n <= README_MAX_LINES, (
        f"README.md has {n} lines (at most {README_MAX_LINES}; the manual goes to docs/)"
    )


def test_every_relative_link_resolves():
    bad = []
    anchors = {}
    for path in markdown_pages():
        with open(path) as fh:
            text = fh.read()
        # no links inside code blocks or code spans (their brackets are code, not links)
        text = re.sub(r"```.*?```", lambda m: "\n" * m.group().count("\n"), text, flags=re.S)
        text = re.sub(r"`[^`\n]*`", "``", text)
        for m in MD_LINK.finditer(text):
            target = m.group(1)
            if re.match(r"[a-z]+:", target):  # https:, mailto: ...
                continue
            file_part, _, anchor = target.partition("#")
            dest = os.path.normpath(os.path.join(os.path.dirname(path), file_part)) if file_part else path
            where = f"{os.path.relpath(path, ROOT)}:{text.count(chr(10), 0, m.start()) + 1}: {target}"
            if not os.path.exists(dest):
                bad.append(f"{where} (no such file)")
            elif anchor:
                if not dest.endswith(".md"):
                    bad.append(f"{where} (an anchor into a file that is not markdown)")
                    continue
                if dest not in anchors:
                    anchors[dest] = page_headings(dest)
                if anchor not in anchors[dest]:
                    bad.append(f"{where} (no such heading)")
    assert not bad, "links of README.md and docs/ that do not resolve:\n  " + "\n  ".join(bad)
