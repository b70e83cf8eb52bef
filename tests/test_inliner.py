"""The inliner pastes a kernel's module-level non-negative int constants as numbers (so named
port and parameter positions read as literals in the generated schedule) and imports every
other global; ``blocks.helpers.port_offsets`` gives the positions from the port declarations."""
from __future__ import annotations

import pytest

from blocksim.block import In, Out
from blocksim.inliner import instantiate, parse_kernel

from blocks.helpers import port_offsets

P_GAIN = 3             # a named parameter position
NEGATIVE = -2          # not pasted: a negative literal could change an expression's meaning
SCALE = 2.5            # a float constant stays a global


def kernel_named(t, x, z, u, p, y):
    y[0] = p[P_GAIN] * u[P_GAIN + 1] * SCALE + NEGATIVE


def kernel_literal(t, x, z, u, p, y):
    y[0] = p[3] * u[3 + 1] * SCALE + NEGATIVE


def _lines(fn):
    ks = parse_kernel(fn)
    argmap = dict(zip(ks.args, ["t", "vx", "vz", "vu", "vp", "vy"]))
    aliases = {name: f"_G_{name}" for name in ks.globals}
    return ks, instantiate(ks, "_b1_", argmap, aliases, "    ")


def test_int_constants_are_pasted_as_numbers():
    named, named_lines = _lines(kernel_named)
    literal, literal_lines = _lines(kernel_literal)
    assert named_lines == literal_lines == ["    vy[0] = vp[3] * vu[3 + 1] * _G_SCALE + _G_NEGATIVE"]
    assert named.globals == literal.globals == {"SCALE", "NEGATIVE"}


def test_port_offsets_count_the_widths_before_each_port():
    ports = {"a": In(width=2), "b": In(width=1), "c": In(width=3), "d": In(), "e": In(width=1)}
    assert port_offsets(ports, "a", "b", "c", "d") == (0, 2, 3, 6)
    assert port_offsets({"y": Out(width=4), "z": Out(width=1)}, "z") == (4,)
    with pytest.raises(ValueError, match="'e'"):
        port_offsets(ports, "e")        # after 'd', whose width is not fixed
    with pytest.raises(ValueError, match="'nope'"):
        port_offsets(ports, "nope")
