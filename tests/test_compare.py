"""``blocksim compare``: the peak deviation and IAE it reports equal the closed forms for a known
waveform, held samples are left out, and the CLI prints one row per diagram and writes the figure."""
from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest

from blocksim.compare import run_compare

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# u = 3600 + A sin(2 pi 100 t) (+ a 300 V bump while 'seq.hold' is 1, which must not count)
DIAGRAM = """
blocksim: 1
name: NAME
solver: {method: ode4, dt: 1.0e-4, stop_time: 0.6}
blocks:
  wave: {type: sources.Sine, params: {amplitude: AMP, frequency_hz: 100, bias: 3600}}
  bump: {type: sources.Step, params: {step_time: 0.5, initial: 0, final: 300}}
  seq:  {type: sources.Step, params: {step_time: 0.5, initial: 0, final: 1}}
  udc:  {type: math.Sum, params: {signs: "++"}}
connections:
  - wave.y -> udc.u1
  - bump.y -> udc.u2
log:
  signals: [udc.y, seq.y]
metrics:
  udc: udc.y
  udc_ref_v: 3600
  segments: [{name: a, start: 0.0, end: 0.2}, {name: b, start: 0.2, end: 0.6, disturbance: 0.2}]
"""


def _diagram(tmp_path, name, amp):
    path = tmp_path / f"{name}.yaml"
    path.write_text(DIAGRAM.replace("NAME", name).replace("AMP", str(amp)))
    return str(path)


def test_peak_deviation_and_iae_are_the_closed_forms(tmp_path):
    import blocksim.compare as C
    paths = [_diagram(tmp_path, "small", 20.0), _diagram(tmp_path, "large", 50.0)]
    rows = run_compare(paths, None, str(tmp_path / "out"), overrides={})
    # no 'no.such' signal: measured against the constant 3600 V; 'seq.y' > 0.5 marks held samples
    rows = [C.summarize(r["h5"], reference="no.such", hold="seq.y") | {"diagram": r["diagram"]} for r in rows]
    for row, amp in zip(rows, (20.0, 50.0)):
        # after the first segment (t >= 0.2) and before the hold (t < 0.5): 30 whole 100 Hz periods
        assert row["peak_dev_v"] == pytest.approx(amp, rel=1e-4)
        assert row["iae_vs"] == pytest.approx(amp * 2 / math.pi * 0.3, rel=2e-3)
        # the fluctuation is the metrics' (docs/metrics.md): the last periods of segment b hold the bump
        assert row["pp_v"] == pytest.approx(2 * amp + 300, rel=1e-3)


def test_cli_compare_table_and_figure(tmp_path):
    paths = [_diagram(tmp_path, "small", 20.0), _diagram(tmp_path, "large", 50.0)]
    res = subprocess.run([sys.executable, os.path.join(ROOT, "cli.py"), "compare", *paths, "--out", str(tmp_path / "o"),
                          "--markdown"], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    lines = [line for line in res.stdout.splitlines() if line.startswith("| small") or line.startswith("| large")]
    assert len(lines) == 2
    assert os.path.isfile(tmp_path / "o" / "compare-default.png")
