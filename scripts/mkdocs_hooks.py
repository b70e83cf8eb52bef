"""MkDocs hooks of the documentation site (``mkdocs.yml``, ``hooks:``).

Links to repository files outside ``docs/``: the pages are read on the repository's web view as
well as on the site, and there a page may link a file beside ``docs/`` (``../README.md``,
``../benchmarks/README.md``). The site holds only ``docs/``, so such a link would be dead there
and MkDocs warns on it (an error under ``--strict``). Before a page is converted, this hook
checks each such link: a target that exists in the repository is written as its repository path
in code (the link's text kept before it when it says something else); one that does not exist is
a warning, so ``mkdocs build --strict`` still fails on a broken link. Links inside ``docs/`` are
left to MkDocs' own checks (``validation:`` in ``mkdocs.yml``), which also check anchors.
"""
from __future__ import annotations

import logging
import os
import re
from typing import Any

log = logging.getLogger("mkdocs.hooks.repository_links")

# A fenced code block, kept as it is.
FENCE = re.compile(r"^[ \t]*(?P<mark>`{3,}|~{3,})[^\n]*\n.*?^[ \t]*(?P=mark)[ \t]*$", re.M | re.S)
# An inline code span (kept as it is), or a link or image: [text](target "title").
SPAN_OR_LINK = re.compile(r"(?P<code>(?P<ticks>`+).+?(?<!`)(?P=ticks)(?!`))"
                          r"|(?P<link>(?P<bang>!?)\[(?P<text>[^\]]*)\]\(\s*<?(?P<target>[^)\s>]+)>?"
                          r"(?:\s+\"[^\"]*\")?\s*\))", re.S)
URL = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def outside_link(text: str, repo_path: str) -> str:
    """What a link to the repository file ``repo_path`` becomes: the path in code, after the
    link's text unless that text is the path already."""
    code = f"`{repo_path}`"
    shown = text.strip().strip("`")
    if shown in (repo_path, os.path.basename(repo_path)) or not shown:
        return code
    return f"{text} ({code})"


def rewrite_outside_links(markdown: str, page_path: str, docs_dir: str, repo_dir: str) -> tuple[str, list[str]]:
    """``markdown`` of the page at ``page_path`` with each link to a file of ``repo_dir`` outside
    ``docs_dir`` rewritten (:func:`outside_link`), and the targets of such links that name no file
    or folder of the repository."""
    docs_dir, repo_dir = os.path.realpath(docs_dir), os.path.realpath(repo_dir)
    missing: list[str] = []

    def replace(match: re.Match) -> str:
        if match["code"] is not None:
            return match[0]
        target = match["target"]
        if URL.match(target) or target.startswith("#"):
            return match[0]
        file_part = target.split("#", 1)[0].split("?", 1)[0]
        resolved = os.path.realpath(os.path.join(os.path.dirname(page_path), file_part))
        if resolved == docs_dir or resolved.startswith(docs_dir + os.sep):
            return match[0]                 # a page of the site: MkDocs checks it
        if not (resolved.startswith(repo_dir + os.sep) and os.path.exists(resolved)):
            missing.append(target)
            return match[0]
        return outside_link(match["text"], os.path.relpath(resolved, repo_dir).replace(os.sep, "/"))

    pieces, start = [], 0
    for fence in FENCE.finditer(markdown):
        pieces += [SPAN_OR_LINK.sub(replace, markdown[start:fence.start()]), fence[0]]
        start = fence.end()
    pieces.append(SPAN_OR_LINK.sub(replace, markdown[start:]))
    return "".join(pieces), missing


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any, **kwargs: Any) -> str:
    repo_dir = os.path.dirname(os.path.abspath(config.config_file_path))
    text, missing = rewrite_outside_links(markdown, page.file.abs_src_path, config.docs_dir, repo_dir)
    for target in missing:
        log.warning("Doc file '%s' links to '%s', which is no file of the repository", page.file.src_uri, target)
    return text
