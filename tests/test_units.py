"""Units and labels of logged signals (docs/diagram-format.md, "Logging"): a port's declared unit
and a log entry's ``unit``/``label`` reach the HDF5 dataset attributes, the log reader, the axis
labels of ``blocksim plot`` (read back from the matplotlib figure) and the metrics table; a bad
log entry is an error at its FILE:LINE:COL.

The expected units are the ones the block classes and the diagram text declare, read from them
here, not from the log."""
from __future__ import annotations

from pathlib import Path

import h5py
import pytest

import blocksim
import cli
from blocksim import plotting, registry
from blocksim.compiler import build_layout
from blocksim.h5log import open_log
from blocksim.metrics import compute, format_table

# sources.Clock declares the unit 's' on its output; the Sine declares none, the log entry gives it
DIAGRAM = """\
blocksim: 1
name: units
solver: {method: ode4, dt: 1.0e-3, stop_time: 0.2}
blocks:
  clk:  {type: sources.Clock}
  late: {type: sources.Clock}
  wave: {type: sources.Sine, params: {amplitude: 2.0, frequency_hz: 10, bias: 5.0}}
connections: []
log:
  signals:
    - clk.y
    - {signal: wave.y, unit: V, label: "DC-link voltage"}
    - {signal: late.y, unit: ms}
metrics:
  signal: wave.y
  reference: 5.0
  fundamental_hz: 10
  ripple_hz: 10
  cycles: 1
plots:
  v:
    panels:
      - signals: [wave.y]
        tracking: true
"""


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("units")
    (d / "units.yaml").write_text(DIAGRAM)
    path = d / "units.h5"
    blocksim.load(str(d / "units.yaml")).compile().run(log=str(path))
    return path


def _port_unit(type_name: str, port: str) -> str:
    return registry.lookup(type_name).outputs[port].unit


def test_declared_units_and_labels_reach_the_hdf5_attributes(log):
    clock_unit = _port_unit("sources.Clock", "y")
    assert clock_unit == "s"                                  # the premise: the block declares a unit
    assert _port_unit("sources.Sine", "y") == ""
    with h5py.File(log, "r") as fh:
        clk, wave, late = (fh["signals"][n].attrs for n in ("clk/y", "wave/y", "late/y"))
        assert (clk["unit"], clk["signal"], clk["label"]) == (clock_unit, "clk.y", "clk.y")
        assert (wave["unit"], wave["signal"], wave["label"]) == ("V", "wave.y", "DC-link voltage")
        assert (late["unit"], late["label"]) == ("ms", "late.y")   # the log entry's unit beats the port's
    with open_log(log) as lg:
        info = lg.info("wave/y")
    assert (info.signal, info.label, info.unit, info.axis_label()) == ("wave.y", "DC-link voltage", "V",
                                                                       "DC-link voltage [V]")


def test_declared_units_reach_the_plot_axis_labels(log, tmp_path):
    fig = plotting.signals_figure([str(log)], ["clk.y", "wave.y", "late/y"])
    assert [ax.get_ylabel() for ax in fig.axes] == [f"clk.y [{_port_unit('sources.Clock', 'y')}]",
                                                    "DC-link voltage [V]", "late.y [ms]"]
    # the legend names each signal as the diagram writes it, whatever the command line wrote
    assert [t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()] == ["clk.y", "wave.y", "late.y"]
    plotting.plt.close(fig)
    # a plot view's panel without a ylabel takes its first signal's label and unit
    fig = plotting.preset_figure([str(log)], "v")
    assert fig.axes[0].get_ylabel() == "DC-link voltage [V]"
    plotting.plt.close(fig)
    assert cli.main(["plot", str(log), "wave.y", "-o", str(tmp_path / "w.png")]) == 0
    assert (tmp_path / "w.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_metrics_table_takes_the_logged_unit(log):
    # the section's labels give no unit: the table shows the controlled signal's logged one
    rows = compute(str(log), segments=False)
    assert rows[0]["tracking"]["labels"]["unit"] == "V"
    table = format_table(rows)
    fluctuation = next(line for line in table.splitlines() if line.startswith("fluctuation dy_pp "))
    assert fluctuation.split()[2] == "V"
    assert float(fluctuation.split()[3]) == pytest.approx(4.0, rel=1e-3)   # 2 * amplitude


def test_a_subsystem_signal_keeps_its_written_name():
    # diagrams/dc_motor_pi.yaml logs 'motor/current.y' (inside the subsystem 'motor') and the
    # subsystem output 'motor.speed': the dataset paths have slashes, the written names stay
    root = Path(__file__).resolve().parents[1]
    layout = build_layout(blocksim.load(str(root / "diagrams" / "dc_motor_pi.yaml")), {})
    names = {s.name: s.signal for s in layout.log_signals}
    assert names["motor/current/y"] == "motor/current.y" and names["motor/speed"] == "motor.speed"


BAD_ENTRIES = [
    # (the entry, the text whose position the error names, the message)
    ("{signal: wave.y, units: V}", "units", "unknown key of a logged signal 'units'; did you mean 'unit'?"),
    ("{signal: wave.y, unit: 3}", "3", "the unit of logged signal 'wave.y' must be text, got 3"),
    ("{signal: wave.y, unit: [V]}", "[V]", "the unit of logged signal 'wave.y' must be text, got ['V']"),
    ("{signal: wave.y, label: {a: 1}}", "{a: 1}", "the label of logged signal 'wave.y' must be text"),
    ("{unit: V}", "{unit: V}", "a logged signal written as a mapping needs 'signal'"),
    ("{signal: 7}", "7", "a logged signal must be 'block.port', got 7"),
    ("[wave.y]", "[wave.y]", "a logged signal must be 'block.port' or {signal: block.port"),
    ("{signal: nope.y, unit: V}", "nope.y", "log: no signal 'nope.y': no block 'nope'"),
]


@pytest.mark.parametrize("entry, at, message", BAD_ENTRIES)
def test_a_bad_log_entry_is_an_error_at_its_place(tmp_path, capsys, entry, at, message):
    text = DIAGRAM.replace('{signal: wave.y, unit: V, label: "DC-link voltage"}', entry)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    line_no = next(i for i, line in enumerate(text.splitlines(), 1) if entry in line)
    col = text.splitlines()[line_no - 1].index(at) + 1
    code = cli.main(["check", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith(f"{path}:{line_no}:{col}: error: {message}"), err
