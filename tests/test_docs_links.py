"""The documentation's relative links resolve, and nothing in the docs, the README or the code
points outside the repository (a ``shared/`` folder or a design file that only a working copy
has)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# [text](target) and ![alt](target); the target ends at whitespace or the closing parenthesis
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^\s*(```|~~~)")
# references to material outside the repository
OUTSIDE = re.compile(r"(?<![\w.-])(shared/|DESIGN\.md)")


def markdown_files() -> list[Path]:
    """README.md, every page under docs/ and benchmarks/README.md."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), ROOT / "benchmarks" / "README.md"]


def text_files() -> list[Path]:
    """The files the outside-reference check reads: the Markdown files, and the Python and YAML
    files of the packages, the diagrams, the scripts and the benchmarks (this test file, which
    names what it looks for, aside)."""
    code = [path for folder in ("blocksim", "blocks", "controllers", "diagrams", "scripts", "benchmarks", "tests")
            for pattern in ("*.py", "*.yaml") for path in sorted((ROOT / folder).rglob(pattern))]
    return [*markdown_files(), ROOT / "cli.py", *(p for p in code if p != Path(__file__).resolve())]


def relative_links(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every relative link outside fenced code blocks: not a URL, not
    a mail address, not a bare anchor; the anchor and query are cut off."""
    links = []
    in_fence = False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        if in_fence:
            continue
        for match in LINK.finditer(line):
            target = match.group(1)
            if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target) or target.startswith("#"):
                continue
            target = target.split("#", 1)[0].split("?", 1)[0]
            if target:
                links.append((number, target))
    return links


def broken_links(path: Path) -> list[str]:
    """``FILE:LINE: target`` for each relative link of ``path`` that names no existing file or
    folder."""
    text = path.read_text(encoding="utf-8")
    return [f"{path}:{number}: {target}" for number, target in relative_links(text)
            if not (path.parent / target).exists()]


def outside_references(path: Path) -> list[str]:
    """``FILE:LINE: text`` for each line of ``path`` that refers to ``shared/`` or ``DESIGN.md``."""
    found = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if OUTSIDE.search(line):
            found.append(f"{path}:{number}: {line.strip()}")
    return found


@pytest.mark.parametrize("path", markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(path):
    assert not broken_links(path), "broken relative links:\n" + "\n".join(broken_links(path))


@pytest.mark.parametrize("path", text_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_reference_outside_the_repository(path):
    found = outside_references(path)
    assert not found, "references to files outside the repository:\n" + "\n".join(found)


def test_the_checks_find_what_they_look_for(tmp_path):
    """The two checks on a page written to fail them: a missing file, a good link, a URL and an
    anchor, a link inside a code fence, and both kinds of outside reference."""
    (tmp_path / "there.md").write_text("x\n", encoding="utf-8")
    page = tmp_path / "page.md"
    page.write_text(
        "[ok](there.md#part) [web](https://example.org/x.md) [anchor](#top)\n"
        "![missing](figures/none.png) and [gone](../nowhere.md)\n"
        "```\n[in a fence](not-checked.md)\n```\n"
        "see shared/crh5-model.md and DESIGN.md §2\n", encoding="utf-8")
    assert broken_links(page) == [f"{page}:2: figures/none.png", f"{page}:2: ../nowhere.md"]
    assert outside_references(page) == [f"{page}:6: see shared/crh5-model.md and DESIGN.md §2"]
