"""Block-type registry: types register themselves by name; the engine never imports a concrete block.

Built-in and third-party libraries are found through the ``blocksim.blocks`` entry-point group
(each entry names a module that registers its blocks on import); a diagram can also name a
module with ``imports: [my.module]`` or use ``type: my.module:MyBlock``.
"""
from __future__ import annotations

import difflib
import importlib
from importlib import metadata

from .block import Block

_TYPES: dict[str, type[Block]] = {}
_loaded = False


def register(cls: type[Block]) -> type[Block]:
    """Class decorator: add a block type under its ``type_name``."""
    if not cls.type_name:
        raise TypeError(f"{cls.__name__} has no type_name")
    existing = _TYPES.get(cls.type_name)
    if existing is not None and existing.__qualname__ != cls.__qualname__:
        raise TypeError(f"block type '{cls.type_name}' registered twice ({existing.__module__}, {cls.__module__})")
    _TYPES[cls.type_name] = cls
    return cls


def load_libraries() -> None:
    """Import every module announced under the ``blocksim.blocks`` entry points (once)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    found = False
    for ep in metadata.entry_points(group="blocksim.blocks"):
        importlib.import_module(ep.value.split(":")[0])
        found = True
    if not found:  # running from a source tree that was never installed
        try:
            importlib.import_module("blocks")
        except ImportError:
            pass


def all_types() -> dict[str, type[Block]]:
    """Every registered type, keyed by full name."""
    load_libraries()
    return dict(sorted(_TYPES.items()))


def _short_names() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for full in _TYPES:
        out.setdefault(full.rsplit(".", 1)[-1], []).append(full)
    return out


def lookup(name: str) -> type[Block]:
    """Find a type by full name (``math.Gain``), by unique short name (``Gain``) or as
    ``module.path:ClassName``. Raises KeyError with a message that suggests close names."""
    load_libraries()
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise KeyError(f"cannot load block type '{name}': {exc}") from None
        if not (isinstance(cls, type) and issubclass(cls, Block)):
            raise KeyError(f"'{name}' is not a blocksim Block class")
        return cls
    if name in _TYPES:
        return _TYPES[name]
    shorts = _short_names()
    if name in shorts and len(shorts[name]) == 1:
        return _TYPES[shorts[name][0]]
    if name in shorts:
        raise KeyError(f"block type '{name}' is ambiguous: use one of {', '.join(sorted(shorts[name]))}")
    candidates = list(_TYPES) + list(shorts)
    close = difflib.get_close_matches(name, candidates, n=3, cutoff=0.5)
    lowered = {c.lower(): c for c in candidates}
    if name.lower() in lowered and lowered[name.lower()] not in close:
        close.insert(0, lowered[name.lower()])
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise KeyError(f"unknown block type '{name}'{hint}")
