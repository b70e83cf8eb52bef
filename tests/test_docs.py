"""The shipped docs and diagrams stay in step with the code."""
from __future__ import annotations

import glob
import os

import pytest

import blocksim
from blocksim import registry
from blocksim.docs import block_reference_markdown

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_blocks_md_is_current():
    with open(os.path.join(ROOT, "docs", "blocks.md"), encoding="utf-8") as fh:
        assert fh.read() == block_reference_markdown(), "run: blocksim blocks --markdown"


def test_every_block_documents_ports_and_equations():
    for name, cls in registry.all_types().items():
        doc = cls.__doc__ or ""
        assert "| port |" in doc, f"{name}: docstring lacks a ports table"
        assert "Equation" in doc, f"{name}: docstring lacks its equations"


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(ROOT, "diagrams", "*.yaml"))))
def test_shipped_diagrams_compile(path):
    sim = blocksim.load(path).compile()
    result = sim.run(stop_time=min(sim.stop_time, 0.05), log=False)
    assert result.steps > 0
