"""The structure of a compiled diagram in words: what its schedule's source depends on (blocks,
their types, rates, states, wiring, structural parameters and parameter room, the solver, the
logged signals, the engine), kept beside each cached schedule so that a new compile can say
what changed since the last schedule of the same diagram ("new structure: ...").

Parameter *values* are not part of it: they live in the parameter memory, and a change of one,
or of a table's length within its room (:func:`blocksim.block.parameter_capacity`), runs on the
same schedule. This record is a diagnostic only: a cache folder that cannot hold it loses the
explanation, never a run.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from typing import Any

from .layout import Layout

#: How many differences a reason names before it says how many more there are.
MAX_REASONS = 3


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if hasattr(value, "tolist"):
        value = value.tolist()
    return str(value)


def describe(layout: Layout, engine: str) -> dict[str, dict[str, str]]:
    """The structure of ``layout`` as sections of named fields (all text, so that two records
    compare field by field and a difference reads as it is). ``engine``: what else the
    schedule's name hashes (kernel sources, numba and Python versions, settings)."""
    dt = layout.dt
    out: dict[str, dict[str, str]] = {"solver": {"method": layout.method, "dt": f"{dt:g} s"}}
    for node in layout.nodes:
        entry = {"type": node.cls.type_name, "rate": node.rate.describe(dt) if node.rate else "-",
                 "states": f"{node.block.n_x} continuous, {node.block.n_z} discrete",
                 "outputs": ", ".join(f"{o}[{node.block.out_widths[o]}]" for o in node.out_ports) or "none",
                 "inputs": ", ".join(f"{port} <- {src}.{sport}" for port, (src, sport) in node.drivers.items())
                 or "none",
                 "parameter room": f"{node.p_slice[1] - node.p_slice[0]} numbers"}
        for pname, spec in node.cls.params.items():
            if spec.structural:
                entry[f"parameter '{pname}'"] = _show(node.block.values[pname])
        out[f"block '{node.path}'"] = entry
    out["log"] = {"signals": ", ".join(s.label for s in layout.log_signals) or "none"}
    out["engine"] = {"kernels and versions": engine}
    return out


def _diff(old: dict[str, dict[str, str]], new: dict[str, dict[str, str]]) -> list[str]:
    lines = []
    for section in new:
        if section not in old:
            lines.append(f"{section} added" + (f" ({new[section]['type']})" if "type" in new[section] else ""))
    for section in old:
        if section not in new:
            lines.append(f"{section} removed")
    for section, fields in new.items():
        before = old.get(section)
        if before is None:
            continue
        for key in sorted(set(fields) | set(before)):
            if fields.get(key) != before.get(key):
                if section == "engine":
                    lines.append("the engine changed (a block kernel's source, numba, Python or a compile setting)")
                else:
                    lines.append(f"{section} {key}: {before.get(key, '-')} -> {fields.get(key, '-')}")
    return lines


def reason(known: list[dict[str, dict[str, str]]], new: dict[str, dict[str, str]]) -> str:
    """Why a schedule of ``new`` structure had to be compiled, given the structures of the last
    schedules compiled for the same diagram (``known``, most recent first): the differences from
    the closest of them."""
    if not known:
        return "first compile of this diagram with this cache"
    lines = min((_diff(old, new) for old in known), key=len)
    if not lines:
        return "its compiled code is not in the cache (removed, or compiled by another numba)"
    more = f"; and {len(lines) - MAX_REASONS} more" if len(lines) > MAX_REASONS else ""
    return "new structure: " + "; ".join(lines[:MAX_REASONS]) + more


def _key(diagram_file: str) -> str:
    return hashlib.sha256(os.path.abspath(diagram_file).encode()).hexdigest()[:16]


def _read(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def write_quietly(path: str, text: str) -> None:
    """Write ``text`` to ``path`` in the cache (a temporary file beside it, then renamed over
    it), best effort: a cache that cannot hold a record loses only the record."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".record.", suffix=".tmp", dir=os.path.dirname(path))
    except OSError:
        return
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.remove(tmp)


#: How many structures of one diagram are kept to explain the next compile.
HISTORY = 8


def known_structures(root: str, diagram_file: str) -> list[dict[str, dict[str, str]]]:
    """The structures of the last schedules compiled for ``diagram_file`` in cache folder ``root``,
    most recent first."""
    data = _read(os.path.join(root, f"last-{_key(diagram_file)}.json"))
    entries = data.get("schedules") if isinstance(data, dict) else None
    if not isinstance(entries, list):
        return []
    return [e["structure"] for e in entries if isinstance(e, dict) and isinstance(e.get("structure"), dict)]


def remember(root: str, diagram_file: str, digest: str, structure: dict[str, dict[str, str]]) -> None:
    """Record ``structure`` (schedule ``digest``) as the most recent one of ``diagram_file``."""
    path = os.path.join(root, f"last-{_key(diagram_file)}.json")
    data = _read(path)
    entries = data.get("schedules") if isinstance(data, dict) else None
    entries = [e for e in entries if isinstance(e, dict) and e.get("digest") != digest] \
        if isinstance(entries, list) else []
    write_quietly(path, json.dumps({"diagram": os.path.abspath(diagram_file),
                                    "schedules": [{"digest": digest, "structure": structure}, *entries][:HISTORY]},
                                   indent=1, sort_keys=True))
