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
    res = subprocess.run([sys.executable, os.path.join(ROOT, "cli.py"), "compare", paths[0], "--out", str(tmp_path / "o"),
                          "--band", "0.01"], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[0] == "scenario: default, settling band +-1 %"


DIP = """
blocksim: 1
name: dip
solver: {method: ode4, dt: 1.0e-4, stop_time: 0.8}
blocks:
  ref:  {type: sources.Constant, params: {value: 3600}}
  kick: {type: sources.Step, params: {step_time: 0.3, initial: 0, final: 1}}
  lag:  {type: continuous.TransferFunction, params: {num: [1], den: [TAU, 1]}}
  drop: {type: math.Gain, params: {k: 200}}
  back: {type: math.Gain, params: {k: 200}}
  udc:  {type: math.Sum, params: {signs: "+-+"}}
connections:
  - kick.y -> [lag.u, drop.u]
  - lag.y -> back.u
  - ref.y -> udc.u1
  - drop.y -> udc.u2
  - back.y -> udc.u3
log:
  signals: [udc.y]
metrics:
  udc: udc.y
  udc_ref_v: 3600
  segments: [{name: a, start: 0.0, end: 0.3}, {name: b, start: 0.3, end: 0.8, disturbance: 0.3}]
"""


@pytest.mark.parametrize("band, band_v", [(None, 72.0), (0.01, 36.0), (0.005, 18.0)])
def test_compare_band_replaces_the_settling_band(tmp_path, band, band_v):
    # u = U* - 200 e^(-(t - 0.3)/tau) from 0.3 s: its 10 ms centred average enters U* +- band_v at
    # tau ln(200 k / band_v) after the step, k = (2 tau / T) sinh(T / 2 tau) (docs/metrics.md)
    tau, t_avg = 0.03, 0.01
    path = tmp_path / "dip.yaml"
    path.write_text(DIP.replace("TAU", str(tau)))
    row = run_compare([str(path)], None, str(tmp_path / "out"), overrides={}, band=band)[0]
    k = 2 * tau / t_avg * math.sinh(t_avg / (2 * tau))
    assert row["settling_s"] == pytest.approx(tau * math.log(200 * k / band_v), abs=2e-4)


def test_compare_refuses_a_bad_band_before_running(tmp_path):
    from blocksim.metrics import MetricsError
    with pytest.raises(MetricsError, match="settling band"):
        run_compare([_diagram(tmp_path, "small", 20.0)], None, str(tmp_path / "never"), overrides={}, band=1.5)
    assert not os.path.exists(tmp_path / "never")
    res = subprocess.run([sys.executable, os.path.join(ROOT, "cli.py"), "compare", _diagram(tmp_path, "small", 20.0),
                          "--out", str(tmp_path / "never"), "--band", "0"], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2 and "argument --band: the settling band" in res.stderr and "Traceback" not in res.stderr
    assert not os.path.exists(tmp_path / "never")
