"""Plots that read (blocksim/plotting.py): a dense waveform is drawn as the min/max of its samples
in each pixel column (checked against numpy's min/max over the samples of each column, computed
here), a smooth one as a line; ``blocksim plot A.h5 B.h5 SIGNAL...`` overlays runs with one trace
per (run, signal); legends sit outside the data; the reference is drawn above the traces; the
title names the diagram, the scenario and the overrides; compare's runs are told apart and its
band has a legend entry."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

import blocksim
import cli
from blocksim import plotting

# a 50 Hz wave of amplitude AMP for 2 s at 0.1 ms (20,000 samples: ~22 per pixel column), a slow
# first-order lag of a step (smooth: a line), and a scenario parameter
DIAGRAM = """\
blocksim: 1
name: read
solver: {method: ode4, dt: 1.0e-4, stop_time: 2.0}
parameters:
  amp: 3.0
blocks:
  grid: {type: sources.Sine, params: {amplitude: amp, frequency_hz: 50}}
  kick: {type: sources.Step, params: {step_time: 0.5, final: 1.0}}
  lag:  {type: continuous.TransferFunction, params: {num: [1], den: [0.2, 1]}}
connections:
  - kick.y -> lag.u
log:
  signals: [grid.y, kick.y, {signal: lag.y, label: lagged step}]
metrics:
  signal: lag.y
  reference: 1.0
  reference_signal: kick.y
plots:
  v:
    panels:
      - signals: [lag.y, kick.y]
        tracking: true
      - signals: [grid.y]
        legend: beside
"""

SCENARIO = """\
blocksim_scenario: 1
name: louder
parameters: {amp: 5.0}
"""


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("read")
    (d / "read.yaml").write_text(DIAGRAM)
    (d / "louder.yaml").write_text(SCENARIO)
    model = blocksim.load(str(d / "read.yaml"))
    model.compile().run(log=str(d / "a.h5"))
    model = blocksim.load(str(d / "read.yaml"), {"kick.step_time": "0.8"}, scenario=str(d / "louder.yaml"))
    model.compile({"kick.step_time": "0.8"}).run(log=str(d / "b.h5"))
    return d


def _independent_minmax(t: np.ndarray, y: np.ndarray, t0: float, t1: float, columns: int):
    """Per column [e_j, e_j+1) of [t0, t1] (the last one closed): (count, min, max), by masks."""
    edges = t0 + (t1 - t0) * np.arange(columns + 1) / columns
    out = []
    for j in range(columns):
        inside = (t >= edges[j]) & ((t < edges[j + 1]) if j < columns - 1 else (t <= t1))
        out.append((int(inside.sum()), y[inside].min() if inside.any() else np.nan,
                    y[inside].max() if inside.any() else np.nan))
    return out


def test_envelope_is_the_min_and_max_of_each_column():
    rng = np.random.default_rng(7)
    t = np.sort(rng.uniform(0.0, 1.3, 5000))
    y = np.sin(2 * np.pi * 50 * t) + 0.1 * rng.standard_normal(t.size)
    for columns in (1, 7, 333, 4000, 9000):      # from one column to more columns than samples
        env = plotting.envelope(t, y, float(t[0]), float(t[-1]), columns)
        expect = _independent_minmax(t, y, float(t[0]), float(t[-1]), columns)
        np.testing.assert_array_equal(env.counts, [c for c, _, _ in expect])
        np.testing.assert_array_equal(env.lo, [lo for _, lo, _ in expect])
        np.testing.assert_array_equal(env.hi, [hi for _, _, hi in expect])
    assert env.counts.sum() == t.size


def _column_values(fill, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lowest and highest y the fill reaches over each column: a fill drawn per column
    (step='mid') is bounded by horizontal edges, one per column, centred on the column."""
    lo = np.full(centres.size, np.nan)
    hi = np.full(centres.size, np.nan)
    width = centres[1] - centres[0]
    for path in fill.get_paths():
        v = path.vertices
        for (x0, y0), (x1, y1) in zip(v[:-1], v[1:]):
            if y0 != y1 or abs(x1 - x0) < 0.1 * width:
                continue                                     # a vertical edge, or none
            k = int(round((0.5 * (x0 + x1) - centres[0]) / width))
            lo[k] = y0 if np.isnan(lo[k]) else min(lo[k], y0)
            hi[k] = y0 if np.isnan(hi[k]) else max(hi[k], y0)
    return lo, hi


def test_a_dense_waveform_is_drawn_as_its_envelope_per_pixel_column(logs):
    fig = plotting.signals_figure([str(logs / "a.h5")], ["grid.y", "lag.y"])
    ax_grid, ax_lag = fig.axes
    with h5py.File(logs / "a.h5", "r") as fh:
        t, y = fh["time"][()], fh["signals/grid/y"][()]
    fill = next(c for c in ax_grid.collections if c.get_gid() == "envelope:grid.y")
    columns = int(round(ax_grid.bbox.width))                 # one column per pixel of the axes
    assert t.size > 10 * columns                             # the premise: many samples per pixel
    expect = _independent_minmax(t, y, float(t[0]), float(t[-1]), columns)
    edges = t[0] + (t[-1] - t[0]) * np.arange(columns + 1) / columns
    lo, hi = _column_values(fill, 0.5 * (edges[:-1] + edges[1:]))
    np.testing.assert_allclose(lo, [e[1] for e in expect], rtol=0, atol=1e-12)
    np.testing.assert_allclose(hi, [e[2] for e in expect], rtol=0, atol=1e-12)
    assert np.nanmax(hi) == pytest.approx(3.0, rel=1e-3) and np.nanmin(lo) == pytest.approx(-3.0, rel=1e-3)
    # no line through the wave's samples: it would zig-zag in every column
    assert not any(line.get_gid() == "trace:grid.y" for line in ax_grid.lines)
    # the smooth lag is a line through its samples, no envelope
    (line,) = [line for line in ax_lag.lines if line.get_gid() == "trace:lagged step" or
               line.get_gid() == "trace:lag.y"]
    assert not any(c.get_gid() and c.get_gid().startswith("envelope:") for c in ax_lag.collections)
    with h5py.File(logs / "a.h5", "r") as fh:
        np.testing.assert_array_equal(line.get_ydata(), fh["signals/lag/y"][()])
    plotting.plt.close(fig)


def test_an_overlay_has_one_trace_per_run_and_signal(logs, tmp_path, capsys):
    a, b = str(logs / "a.h5"), str(logs / "b.h5")
    fig = plotting.signals_figure([a, b], ["kick.y", "lag.y"])
    assert [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes] == [
        ["a: kick.y", "b: kick.y"], ["a: lag.y", "b: lag.y"]]
    for ax in fig.axes:
        traces = [line for line in ax.lines if (line.get_gid() or "").startswith("trace:")]
        assert len(traces) == 2
        first, second = traces
        # the second run does not hide the first: another style, thinner, drawn over it
        assert first.get_linestyle() != second.get_linestyle() and first.get_linewidth() > second.get_linewidth()
        assert second.get_zorder() > first.get_zorder()
    steps = [line for line in fig.axes[0].lines if (line.get_gid() or "").startswith("trace:")]
    rise = [float(line.get_xdata()[np.argmax(line.get_ydata() > 0.5)]) for line in steps]
    assert rise == pytest.approx([0.5, 0.8], abs=1e-9)        # each run's own step time
    plotting.plt.close(fig)
    # the command line: logs first (recognised as HDF5 logs), then signals
    assert cli.main(["plot", a, b, "kick.y", "lag.y", "-o", str(tmp_path / "both.png")]) == 0
    assert (tmp_path / "both.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli.main(["plot", a, b, "--preset", "v", "-o", str(tmp_path / "view.png")]) == 0
    capsys.readouterr()
    # every log is an input: the figure may replace none of them
    shutil.copy(b, tmp_path / "b.png")
    before = (tmp_path / "b.png").read_bytes()
    assert cli.main(["plot", a, str(tmp_path / "b.png"), "kick.y", "-o", str(tmp_path / "b.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{tmp_path / 'b.png'}: error: is an input of this command (the log being plotted); it "
                          "is not replaced") and err.count("\n") == 1
    assert (tmp_path / "b.png").read_bytes() == before


@pytest.mark.parametrize("argv, message", [
    (["{a}", "{a}", "kick.y"], "{a}: error: is given twice: each log is overlaid once"),
    (["{a}", "missing.h5", "kick.y"], "missing.h5: error: no such file"),
    (["{a}", "{b}"], "{a}: error: give either signals or --preset (the other arguments are all logs)"),
    (["{a}", "{b}", "nope.y"], "{a}: error: signal 'nope.y' is not in {a} (it has: grid/y, kick/y, lag/y)"),
])
def test_overlay_errors(logs, tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(logs)
    names = {"a": "a.h5", "b": "b.h5"}
    code = cli.main(["plot", *(arg.format(**names) for arg in argv), "-o", str(tmp_path / "x.png")])
    err = capsys.readouterr().err
    assert code == 2 and err == message.format(**names) + "\n"
    assert not (tmp_path / "x.png").exists()


def test_the_title_names_the_diagram_scenario_and_overrides(logs):
    with h5py.File(logs / "b.h5", "r") as fh:          # the run's overrides are recorded
        assert json.loads(fh.attrs["overrides"]) == {"kick.step_time": "0.8"}
        assert json.loads(fh.attrs["scenario"])["name"] == "louder"
    fig = plotting.signals_figure([str(logs / "b.h5")], ["kick.y"])
    title = fig.get_suptitle()
    assert "read" in title and "scenario louder" in title and "kick.step_time=0.8" in title
    plotting.plt.close(fig)
    fig = plotting.signals_figure([str(logs / "a.h5"), str(logs / "b.h5")], ["kick.y"])
    first, second = fig.get_suptitle().splitlines()
    assert first.startswith("a: read") and "scenario default" in first and "kick.step_time" not in first
    assert second.startswith("b: read") and "scenario louder" in second and "kick.step_time=0.8" in second
    plotting.plt.close(fig)


def test_legends_are_outside_the_data_and_the_reference_on_top(logs):
    fig = plotting.preset_figure([str(logs / "a.h5")], "v")
    fig.draw_without_rendering()
    top, bottom = fig.axes[:2]
    above, beside = top.get_legend().get_window_extent(), bottom.get_legend().get_window_extent()
    assert above.y0 >= top.bbox.y1 - 1                       # the default: above the axes
    assert beside.x0 >= bottom.bbox.x1 - 1                   # legend: beside
    traces = [a for a in top.get_children() if (a.get_gid() or "") == "trace:lag.y"]
    reference = [a for a in top.get_children() if (a.get_gid() or "") == "trace:kick.y"]   # reference_signal
    assert traces and reference and min(r.get_zorder() for r in reference) > max(t.get_zorder() for t in traces)
    labels = [t.get_text() for t in top.get_legend().get_texts()]
    assert "±2 % band" in labels and "r = 1" in labels
    plotting.plt.close(fig)


def test_compare_tells_the_runs_apart_and_names_the_band(logs):
    rows = [{"h5": str(logs / "a.h5"), "diagram": "a"},
            {"h5": str(logs / "b.h5"), "diagram": "b", "variant_overrides": {"kick.step_time": "0.8"}}]
    fig = plotting.compare_figure(rows, title="t")
    ax = fig.axes[0]
    first, second = [line for line in ax.lines if (line.get_gid() or "").startswith("trace:")]
    assert first.get_linewidth() > second.get_linewidth() and first.get_linestyle() != second.get_linestyle()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["a", "b (kick.step_time=0.8)", "r (kick.y)", "±2 % band"]
    assert ax.get_legend().get_window_extent().y0 >= ax.bbox.y1 - 1
    plotting.plt.close(fig)


def test_a_preset_overlay_needs_the_view_in_every_log(logs, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    shutil.copy(logs / "a.h5", "a.h5")
    shutil.copy(logs / "b.h5", "noview.h5")
    with h5py.File("noview.h5", "r+") as fh:
        fh.attrs["plots"] = "{}"                     # a log whose diagram declares no plot view
    assert cli.main(["plot", "a.h5", "noview.h5", "--preset", "v", "-o", "x.png"]) == 2
    assert capsys.readouterr().err == ("a.h5: error: noview.h5 declares no plot view 'v': an overlay draws the view "
                                       "of a.h5 over logs that declare it too\n")
    assert not (tmp_path / "x.png").exists()
