"""The documentation site (mkdocs.yml, docs/docs-site.md): the strict build passes, and its API
page documents the public API with every parameter of the real signatures; the generated CLI
reference is current; the site's hook and Griffe extension do what they say."""
from __future__ import annotations

import argparse
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import griffe
import pytest

from blocksim.simulation import RunResult, Simulation
from scripts.cli_reference import argument_rows, cli_reference_markdown
from scripts.griffe_roles import SphinxRoles
from scripts.mkdocs_hooks import rewrite_outside_links

ROOT = Path(__file__).resolve().parent.parent
BUILD_TIMEOUT_S = 120


def mkdocs_build(config: Path, site: Path) -> subprocess.CompletedProcess:
    """``mkdocs build --strict`` of ``config`` into ``site``, from the config's folder."""
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(site)],
                          cwd=config.parent, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The project's site, built once for this module."""
    out = tmp_path_factory.mktemp("site")
    done = mkdocs_build(ROOT / "mkdocs.yml", out)
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-4000:]}"
    return out


def object_section(page: str, identifier: str) -> str:
    """The HTML of one documented object: from its heading to the next object's heading."""
    start = page.find(f'id="{identifier}"')
    assert start >= 0, f"{identifier} is not on the API page"
    end = page.find('class="doc doc-heading"', page.find(">", start))
    return page[start:end if end >= 0 else len(page)]


def documented_names(section: str, title: str) -> list[str]:
    """The names listed under the docstring section ``title`` ("Parameters", "Attributes")."""
    match = re.search(rf">{title}:</th>(.*?)</tr>", section, re.S)
    assert match, f"no '{title}' section in:\n{section[:600]}"
    return re.findall(r"<b><code>(\w+)</code></b>", match.group(1))


def parameter_names(func) -> list[str]:
    return [name for name in inspect.signature(func).parameters if name != "self"]


@pytest.mark.parametrize("method", ["run", "run_batch", "set_param", "snapshot", "restore"])
def test_api_page_lists_simulation_methods_with_their_parameters(site, method):
    page = (site / "api" / "index.html").read_text(encoding="utf-8")
    section = object_section(page, f"blocksim.simulation.Simulation.{method}")
    params = parameter_names(getattr(Simulation, method))
    signature = re.sub(r"<[^>]+>", "", section.split("</code></pre>", 1)[0])
    for name in params:
        assert re.search(rf"\b{name}\b", signature), f"Simulation.{method}: '{name}' not in the signature shown"
    if params:
        assert documented_names(section, "Parameters") == params, f"Simulation.{method}: documented parameters"
    else:
        assert ">Returns:</th>" in section, f"Simulation.{method}: no Returns section"


def test_api_page_lists_run_result_with_its_fields(site):
    page = (site / "api" / "index.html").read_text(encoding="utf-8")
    section = object_section(page, "blocksim.simulation.RunResult")
    assert documented_names(section, "Attributes") == parameter_names(RunResult)


def test_site_has_the_reference_pages(site):
    """The block and CLI references and the API are pages of the site; the research notes are
    reached from their index."""
    for page in ("blocks", "cli", "api", "notes"):
        assert (site / page / "index.html").is_file(), page
    notes = (site / "notes" / "index.html").read_text(encoding="utf-8")
    for record in sorted((ROOT / "docs" / "notes").glob("2*.md")):
        assert (site / "notes" / record.stem / "index.html").is_file(), record.name
        assert f'href="{record.stem}/"' in notes, f"docs/notes/index.md does not link {record.name}"


def test_cli_md_is_current():
    with open(ROOT / "docs" / "cli.md", encoding="utf-8") as fh:
        assert fh.read() == cli_reference_markdown(), "run: python -m scripts.cli_reference"


def test_cli_reference_rows():
    """The rows of a parser made here: a positional with choices, a required option, a
    repeatable one with a metavar, a flag, an optional value and a help with a default."""
    parser = argparse.ArgumentParser(prog="tool")
    parser.add_argument("mode", choices=["a", "b"])
    parser.add_argument("-o", "--output", required=True, help="where")
    parser.add_argument("--set", action="append", metavar="K=V", help="a pair")
    parser.add_argument("--quiet", action="store_true", help="say less")
    parser.add_argument("--markdown", nargs="?", const="", metavar="PATH", help="as Markdown")
    parser.add_argument("--band", type=float, default=0.02, help="band (default %(default)s, 2 %%)")
    assert argument_rows(parser) == [
        "| `mode` | `a` \\| `b` | positional |",
        "| `-o`, `--output` | `OUTPUT` | where (required) |",
        "| `--set` | `K=V` | a pair (repeatable) |",
        "| `--quiet` |  | say less |",
        "| `--markdown` | [`PATH`] | as Markdown |",
        "| `--band` | `BAND` | band (default 0.02, 2 %) |",
    ]


def test_outside_links_are_rewritten_or_reported(tmp_path):
    docs = tmp_path / "docs"
    (docs / "sub").mkdir(parents=True)
    (tmp_path / "README.md").write_text("x\n")
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "run.py").write_text("x\n")
    page = docs / "sub" / "page.md"
    text = ("See the [README](../../README.md#install), [`bench/run.py`](../../bench/run.py),\n"
            "[a page](../other.md), [web](https://example.org/x.md) and [gone](../../nowhere.md).\n"
            "`[in code](../../README.md)`\n"
            "```\n[in a fence](../../README.md)\n```\n")
    out, missing = rewrite_outside_links(text, str(page), str(docs), str(tmp_path))
    assert out == ("See the README (`README.md`), `bench/run.py`,\n"
                   "[a page](../other.md), [web](https://example.org/x.md) and [gone](../../nowhere.md).\n"
                   "`[in code](../../README.md)`\n"
                   "```\n[in a fence](../../README.md)\n```\n")
    assert missing == ["../../nowhere.md"]


def test_strict_build_fails_on_a_broken_outside_link(tmp_path):
    """A site of its own with the project's hook: a link to a missing repository file fails the
    strict build; once the file exists, the page shows its path."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# Home\n\nSee [the notes](../NOTES.txt).\n")
    config = tmp_path / "mkdocs.yml"
    config.write_text(f"site_name: t\nhooks:\n  - {ROOT / 'scripts' / 'mkdocs_hooks.py'}\n")
    failed = mkdocs_build(config, tmp_path / "site")
    assert failed.returncode != 0
    assert "links to '../NOTES.txt', which is no file of the repository" in failed.stderr
    (tmp_path / "NOTES.txt").write_text("notes\n")
    built = mkdocs_build(config, tmp_path / "site")
    assert built.returncode == 0, built.stderr
    assert "the notes (<code>NOTES.txt</code>)" in (tmp_path / "site" / "index.html").read_text()


def test_sphinx_roles_become_optional_cross_references(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text(
        'def helper():\n    """Help."""\n\n\n'
        'class Thing:\n'
        '    """See :meth:`go`, :func:`helper`, :class:`~pkg.Thing` and :data:`os.sep`."""\n\n'
        '    def go(self):\n        """Go."""\n')
    loaded = griffe.load("pkg", search_paths=[str(tmp_path)], extensions=griffe.load_extensions(SphinxRoles))
    assert loaded["Thing"].docstring.value == (
        'See <autoref identifier="pkg.Thing.go" optional><code>go</code></autoref>, '
        '<autoref identifier="pkg.helper" optional><code>helper</code></autoref>, '
        '<autoref identifier="pkg.Thing" optional><code>Thing</code></autoref> and '
        '<autoref identifier="os.sep" optional><code>os.sep</code></autoref>.')


def test_site_folder_is_ignored_by_git():
    ignored = subprocess.run(["git", "check-ignore", "-q", "site/index.html"], cwd=ROOT)
    assert ignored.returncode == 0 or not (ROOT / ".git").exists(), "add site/ to .gitignore"
