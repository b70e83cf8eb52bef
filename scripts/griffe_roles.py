"""A Griffe extension for the API reference of the documentation site (``mkdocs.yml``): the
docstrings cross-reference with Sphinx roles (``:class:`Model```, ``:meth:`run```,
``:func:`~blocksim.outputs.write_file```), which Markdown would show as they are typed. Each
role becomes its name in code, linked to the object's entry when the site documents it (an
optional cross-reference of mkdocs-autorefs: no link, and no warning, when it does not).

A relative name is looked up from the object whose docstring holds it outwards (the object, its
class, its module, its package); ``~`` shows only the last part of the name, as in Sphinx.
"""
from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):`(?P<tilde>~?)(?P<name>[\w.]+)(?:\(\))?`")


def _exists(collection: griffe.ModulesCollection, path: str) -> bool:
    try:
        collection.get_member(path)
    except (KeyError, ValueError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return False
    return True


def resolve(name: str, scope: griffe.Object, collection: griffe.ModulesCollection) -> str:
    """The full path that ``name``, written in the docstring of ``scope``, refers to: the first of
    ``scope.path + "." + name``, then the same from each parent of ``scope``, that names an
    object; else ``name`` as written (an absolute path, or an object the site does not have)."""
    place: griffe.Object | None = scope
    while place is not None:
        candidate = f"{place.path}.{name}"
        if _exists(collection, candidate):
            return candidate
        place = place.parent
    return name


def rewrite(text: str, scope: griffe.Object, collection: griffe.ModulesCollection) -> str:
    """``text`` with every Sphinx role replaced by an optional autorefs cross-reference."""
    def replace(match: re.Match) -> str:
        name = match["name"].strip(".")
        shown = name.rsplit(".", 1)[-1] if match["tilde"] else name
        target = resolve(name, scope, collection)
        return f'<autoref identifier="{html.escape(target)}" optional><code>{html.escape(shown)}</code></autoref>'
    return ROLE.sub(replace, text)


def _objects(obj: griffe.Object):
    """``obj`` and every object defined inside it (aliases, which are imports, aside)."""
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _objects(member)


class SphinxRoles(griffe.Extension):
    """Rewrites the roles of every docstring of a package once the package is loaded, when
    every name it may refer to is known."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        for obj in _objects(pkg):
            if obj.docstring is not None and ":" in obj.docstring.value:
                obj.docstring.value = rewrite(obj.docstring.value, obj, loader.modules_collection)
