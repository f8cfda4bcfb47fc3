"""The README and the pages of docs/: every link resolves inside the repository, every file they
name exists, every command they give starts as written, and every generated table can be found
again by ``make docs``."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.make_docs import blocks, generated_part, replace_blocks

REPOSITORY = Path(__file__).resolve().parents[1]
PAGES = [REPOSITORY / "README.md", *sorted((REPOSITORY / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
CODE = re.compile(r"`([^`\n]+)`")
# A path of the repository named in code: a top-level folder of it, then a file with a suffix.
PATH = re.compile(r"^(?:benchmarks|diagrams|systems|tests|docs|models|active_damping)/[\w./*-]+$")


def _anchors(page: Path) -> set:
    """GitHub's anchors of a page's headings."""
    anchors = set()
    for line in page.read_text().splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            anchors.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return anchors


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_link_resolves_inside_the_repository(page):
    for target in LINK.findall(page.read_text()):
        assert not re.match(r"^[a-z]+://", target), f"{page.name}: {target} leaves the repository"
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        assert resolved.is_file(), f"{page.name}: {target} does not exist"
        assert REPOSITORY in resolved.parents, f"{page.name}: {target} is outside the repository"
        if anchor:
            assert anchor in _anchors(resolved), f"{page.name}: no heading for #{anchor}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_file_named_exists(page):
    for code in CODE.findall(page.read_text()):
        for word in code.split():
            word = word.rstrip(".,;:)")
            if PATH.match(word) and "*" not in word and "NAME" not in word:
                assert (REPOSITORY / word).exists(), f"{page.name}: {word} does not exist"


def _commands():
    seen = {}
    for page in PAGES:
        for code in CODE.findall(page.read_text()):
            if code.startswith((".venv/bin/python benchmarks/", ".venv/bin/active-damping ")):
                seen.setdefault(code, page.name)
    return sorted(seen.items())


def test_the_pages_give_commands():
    assert len(_commands()) > 10


@pytest.mark.parametrize("command, page", _commands(), ids=[c for c, _ in _commands()])
def test_every_command_starts_as_written(command, page):
    """A benchmark script exists and starts (``--help``); the command line's own commands parse
    (with the placeholders a page uses filled in)."""
    words = shlex.split(command)
    if words[0] == ".venv/bin/python":
        script = REPOSITORY / words[1]
        assert script.is_file(), f"{page}: {words[1]} does not exist"
        done = subprocess.run([sys.executable, str(script), "--help"], cwd=REPOSITORY,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, f"{page}: {command}: {done.stderr}"
        return
    from active_damping.diagrams.commands.cli import build_parser
    arguments = [{"SWEEP.yaml": "benchmarks/sweeps/mass_stiffness.yaml", "DIR": "out/x",
                  "SCENARIO": "paper", "ADDRESS": "tcp://127.0.0.1:8786", "N": "2"}.get(w, w)
                 for w in words[1:] if not (w.startswith("[") or w.endswith("]")
                                            or w in ("|", "...", "]..."))]
    try:
        build_parser().parse_args(arguments)
    except SystemExit as error:
        pytest.fail(f"{page}: {command} does not parse ({error})")


def test_make_docs_finds_and_replaces_every_generated_table():
    pages = [page for page in PAGES if page.parent.name == "docs"]
    found = [(page, command) for page in pages for _, command, _ in blocks(page.read_text())]
    assert {page.stem for page, _ in found} >= {"paper", "improvements", "robustness",
                                                 "comparison", "real-cell", "faults",
                                                 "performance", "architecture"}
    for page, command in found:
        text = page.read_text()
        # Fed its own table back, the page is unchanged; fed another, only that block changes.
        index = next(i for i, c, _ in blocks(text) if c == command)
        rest = text.split("\n")[index + 1:]
        start = next(i for i, line in enumerate(rest) if line.strip())
        whole = "(every table below)" in text.split("\n")[index]
        own = "\n".join(rest[start:]) if whole else "\n".join(
            generated_part("\n".join(rest[start:]), False))
        outputs = {c: own if c == command else "\n".join(
            generated_part("\n".join(text.split("\n")[i + 1:]).lstrip("\n"), w))
            for i, c, w in blocks(text)}
        assert replace_blocks(text, outputs).rstrip("\n") == text.rstrip("\n"), page.name


def test_a_generated_table_is_replaced():
    text = "Made by `x`:\n\n| a |\n|---|\n| 1 |\n\nafter\n"
    assert replace_blocks(text, {"x": "noise\n| b |\n|---|\n| 2 |\n"}) == (
        "Made by `x`:\n\n| b |\n|---|\n| 2 |\n\nafter\n")


def test_readme_is_short():
    assert len((REPOSITORY / "README.md").read_text().splitlines()) <= 200
