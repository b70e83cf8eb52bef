"""The shipped docs and diagrams stay in step with the code."""
from __future__ import annotations

import glob
import os

import pytest

import blocksim
from blocksim import registry
from blocksim.block import Block, In, Out, Param
from blocksim.docs import block_reference_markdown, port_rows

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_blocks_md_is_current():
    with open(os.path.join(ROOT, "docs", "blocks.md"), encoding="utf-8") as fh:
        assert fh.read() == block_reference_markdown(), "run: blocksim blocks --markdown"


def test_every_block_documents_its_equations_and_every_port():
    """The docstring gives the equations; the port tables come from the declarations, so a
    hand-written one (which drifts) is refused, and every declared port needs a description."""
    for name, cls in registry.all_types().items():
        doc = cls.__doc__ or ""
        assert "Equation" in doc, f"{name}: docstring lacks its equations"
        assert "| port |" not in doc, f"{name}: the port table is generated; declare the ports' docs instead"
        for row in port_rows(cls):
            assert row.split("|")[-2].strip(), f"{name}: port without a description: {row}"


class _Example(Block):
    """Example block (not registered). Equations: y = u."""

    type_name = "example.Example"
    params = {"mode": Param("choice", "a", choices=("a", "b"), structural=True),
              "extra": Param("bool", False, structural=True)}
    inputs = {"u": In(width=2, doc="input"), "w": In(width="u", feedthrough=False, doc="other")}
    outputs = {"y": Out(width="u", unit="V", doc="output")}

    def input_ports(self):
        ports = {"u": In(width=2, feedthrough=self.values["mode"] == "a", doc="input"), "w": self.inputs["w"]}
        if self.values["extra"]:
            ports["e"] = In(width=1, doc="extra input")
        return ports


def test_port_rows_show_conditional_ports_and_feedthrough():
    assert port_rows(_Example) == [
        "| `u` | in | 2 | yes; no with `mode: b` |  | input |",
        "| `w` | in | as `u` | no |  | other |",
        "| `e` | in | 1 | yes |  | only with `extra: true`: extra input |",
        "| `y` | out | as `u` |  | V | output |",
    ]


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(ROOT, "diagrams", "*.yaml"))))
def test_shipped_diagrams_compile(path):
    sim = blocksim.load(path).compile()
    result = sim.run(stop_time=min(sim.stop_time, 0.05), log=False)
    assert result.steps > 0
