"""The ``blocksim`` command line, run as a subprocess (``python -m cli``) on small diagrams in tmp_path.

Expected values are computed by hand: a Constant 3 through a Gain k is 3k; a Ramp of slope s
integrated from 0 is s t^2 / 2 (which ode4 integrates exactly).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import cli
from blocksim.testing import without_compile_notes

ROOT = Path(__file__).resolve().parents[1]

DEMO = """\
blocksim: 1
name: demo
solver: {method: ode4, dt: 0.01, stop_time: 1.0}
parameters:
  k: 2.0
blocks:
  g: {type: math.Gain, params: {k: k}, sample_time: 0.1}
  c: {type: sources.Constant, params: {value: 3.0}}
  r: {type: sources.Ramp, params: {slope: 1.0}}
  i: {type: continuous.Integrator}
connections:
  - c.y -> g.u
  - r.y -> i.u
log: {signals: [g.y, i.y]}
"""

# A continuous diagram of 10^9 base steps: it runs for minutes unless interrupted.
LONG = """\
blocksim: 1
name: long
solver: {method: ode4, dt: 1.0e-6, stop_time: 1000}
blocks:
  src: {type: sources.Sine, params: {frequency_hz: 1.0}}
  int: {type: continuous.Integrator}
connections:
  - src.y -> int.u
log: {decimation: 1000}
"""


def blocksim(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "cli", *map(str, args)], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture
def demo(tmp_path) -> Path:
    path = tmp_path / "demo.yaml"
    path.write_text(DEMO)
    return path


def read(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    with h5py.File(path, "r") as fh:
        return fh["time"][()], {k: fh["signals"][k][()] for k in ("g/y", "i/y")}, dict(fh.attrs)


# -- check ----------------------------------------------------------------------------------------

def test_check_prints_the_sorted_schedule_with_rates(tmp_path, demo):
    res = blocksim("check", "demo.yaml", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "demo.yaml: diagram 'demo' is valid: 4 blocks, solver ode4, dt = 0.01 s, stop_time = 1 s" in out
    rows = re.findall(r"^\s+(\d+)\s+(\w+)\s+(\S+)\s+(.+?)\s+feedthrough: (.*)$", out, flags=re.M)
    order = [(int(i), name, type_name, rate) for i, name, type_name, rate, _ in rows]
    # 'g' is declared first but reads 'c': the schedule puts the source before it
    assert order == [(0, "c", "sources.Constant", "constant"),
                     (1, "g", "math.Gain", "discrete 0.1 s (10 ticks)"),
                     (2, "r", "sources.Ramp", "continuous"),
                     (3, "i", "continuous.Integrator", "continuous")]


def test_bad_diagram_prints_location_and_exits_2(tmp_path):
    (tmp_path / "bad.yaml").write_text(DEMO.replace("c.y -> g.u", "c.y -> g.x"))
    for command in ("check", "run", "graph"):
        extra = ["-o", "x.dot"] if command == "graph" else []
        res = blocksim(command, "bad.yaml", *extra, cwd=tmp_path)
        assert res.returncode == 2
        # line 12 is '  - c.y -> g.x'; 'g.x' starts at column 12
        assert res.stderr == "bad.yaml:12:12: error: block 'g' (math.Gain): no input port 'x' (its inputs: u)\n"
        assert "Traceback" not in res.stderr + res.stdout


def test_yaml_error_and_missing_file_exit_2(tmp_path):
    (tmp_path / "broken.yaml").write_text("blocksim: 1\nblocks: [\n")
    res = blocksim("check", "broken.yaml", cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.startswith("broken.yaml:3:1: error: YAML syntax error: ")
    res = blocksim("run", "missing.yaml", cwd=tmp_path)
    assert (res.returncode, res.stderr) == (2, "missing.yaml: error: file not found\n")
    assert "Traceback" not in res.stderr


# -- run ------------------------------------------------------------------------------------------

def test_run_writes_hdf5(tmp_path, demo):
    res = blocksim("run", "demo.yaml", "--out", "out/demo.h5", "--no-progress", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "log: out/demo.h5" in res.stdout
    t, sig, attrs = read(tmp_path / "out" / "demo.h5")
    assert len(t) == 101                                   # t = 0, 0.01, ..., 1.0
    np.testing.assert_allclose(t, np.arange(101) * 0.01, atol=1e-12)
    np.testing.assert_array_equal(sig["g/y"], np.full(101, 6.0))            # 3 * k, k = 2
    np.testing.assert_allclose(sig["i/y"], t ** 2 / 2, atol=1e-12)          # integral of the ramp
    assert bool(attrs["complete"]) is True


def test_run_stop_time_and_set(tmp_path, demo):
    res = blocksim("run", "demo.yaml", "--out", "a.h5", "--stop-time", "0.5", "--set", "k=5", "--set", "r.slope=3",
                   cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    t, sig, attrs = read(tmp_path / "a.h5")
    assert len(t) == 51 and t[-1] == pytest.approx(0.5)
    np.testing.assert_array_equal(sig["g/y"], np.full(51, 15.0))           # 3 * 5
    np.testing.assert_allclose(sig["i/y"], 3 * t ** 2 / 2, atol=1e-12)     # slope 3
    assert sig["i/y"][-1] == pytest.approx(0.375)
    # a block parameter wins over the diagram parameter it was written with
    res = blocksim("run", "demo.yaml", "--out", "b.h5", "--set", "g.k=-1.5", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    t, sig, _ = read(tmp_path / "b.h5")
    assert len(t) == 101
    np.testing.assert_array_equal(sig["g/y"], np.full(101, -4.5))


@pytest.mark.parametrize("item, message", [
    ("kk=1", "demo.yaml: error: --set kk: no diagram parameter 'kk'; did you mean 'k'?"),
    ("g.kk=1", "demo.yaml: error: --set g.kk: block 'g' (math.Gain) has no parameter 'kk' (its parameters: k)"),
    ("gg.k=1", "demo.yaml: error: --set gg.k: no block 'gg'; did you mean 'g'?"),
    ("k", "--set: error: --set expects NAME=VALUE, got 'k'"),
    ("k=2*", "--set: error: parameter 'k': invalid expression '2*': invalid syntax"),
])
def test_set_unknown_name_or_bad_value(tmp_path, demo, item, message):
    res = blocksim("run", "demo.yaml", "--out", "x.h5", "--set", item, cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr == message + "\n"
    assert not (tmp_path / "x.h5").exists()


# -- plot, graph, blocks --------------------------------------------------------------------------

def test_plot_writes_png(tmp_path, demo):
    assert blocksim("run", "demo.yaml", "--out", "d.h5", cwd=tmp_path).returncode == 0
    res = blocksim("plot", "d.h5", "g.y", "i/y", "-o", "p.png", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res = blocksim("plot", "d.h5", "nope.y", "-o", "q.png", cwd=tmp_path)
    assert (res.returncode, res.stderr) == (2, "d.h5: error: signal 'nope.y' is not in d.h5 (it has: g/y, i/y)\n")


def test_graph_dot_and_svg(tmp_path, demo):
    res = blocksim("graph", "demo.yaml", "-o", "x.dot", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    dot = (tmp_path / "x.dot").read_text()
    assert dot.startswith('digraph "demo"')
    assert '"c" -> "g"' in dot and '"r" -> "i"' in dot
    res = blocksim("graph", "demo.yaml", "-o", "x.svg", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "<svg" in (tmp_path / "x.svg").read_text()
    res = blocksim("graph", "demo.yaml", "-o", "x.pdf", cwd=tmp_path)
    assert res.returncode == 2 and "must end in .svg, .png or .dot" in res.stderr


def test_blocks_listing_and_markdown(tmp_path):
    res = blocksim("blocks", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "math.Gain" in res.stdout and "sources.Constant" in res.stdout
    res = blocksim("blocks", "--markdown", "tmp/blocks.md", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "## math.Gain" in (tmp_path / "tmp" / "blocks.md").read_text()


# -- golden ---------------------------------------------------------------------------------------

def test_golden_record_compare_and_mismatch(tmp_path, demo):
    res = blocksim("golden", "record", "demo.yaml", "golden.h5", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    res = blocksim("golden", "compare", "demo.yaml", "golden.h5", cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 of 2 signals within tolerance of golden.h5" in res.stdout
    res = blocksim("golden", "compare", "demo.yaml", "golden.h5", "--set", "k=5", cwd=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    # g.y is 15 instead of 6 from t = 0 on; band = atol + rtol * max|golden| = 1e-9 + 1e-6 * 6
    row = next(line for line in res.stdout.splitlines() if line.startswith("g/y"))
    name, max_error, at_t, tolerance, result = row.split()
    assert (name, float(max_error), float(at_t), result) == ("g/y", 9.0, 0.0, "MISMATCH")
    assert float(tolerance) == pytest.approx(6.001e-6, rel=1e-3)
    assert re.search(r"^i/y\s+0\s+0\s+\S+\s+ok$", res.stdout, flags=re.M)
    assert "1 of 2 signals within tolerance of golden.h5" in res.stdout


# -- interruption ---------------------------------------------------------------------------------

def _rows(path: Path) -> int:
    """Rows of /time in a log another process is writing (0 while it cannot be read yet)."""
    try:
        with h5py.File(path, "r", locking=False) as fh:
            return int(fh["time"].shape[0])
    except (OSError, KeyError, RuntimeError):
        return 0


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_interrupted_run_keeps_a_readable_log(tmp_path, signum):
    (tmp_path / "long.yaml").write_text(LONG)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    log = tmp_path / "long.h5"
    proc = subprocess.Popen([sys.executable, "-m", "cli", "run", "long.yaml", "--out", str(log), "--no-progress"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seen = 0
        deadline = time.monotonic() + 60         # compiling the schedule can take a few seconds
        while time.monotonic() < deadline and proc.poll() is None and not seen:
            seen = _rows(log)
            time.sleep(0.1)
        assert proc.poll() is None, "the run ended before it could be interrupted: " + proc.communicate()[1]
        assert seen > 0, "no rows were flushed within 60 s"
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    m = re.fullmatch(r"blocksim: interrupted at t = (\S+) s; (.+) holds (\d+) samples up to the interruption\n",
                     without_compile_notes(err))
    assert m, err
    t_stop, path, rows = float(m.group(1)), m.group(2), int(m.group(3))
    assert path == str(log) and 0 < t_stop < 1000
    with h5py.File(log, "r") as fh:
        assert fh.attrs["complete"] == False   # noqa: E712  (a numpy bool)
        n = fh["time"].shape[0]
        assert n == rows >= seen > 0
        assert fh["signals/int/y"].shape[0] == n        # no chunk half written
        time_ = fh["time"][()]
    np.testing.assert_allclose(np.diff(time_), 1e-3, rtol=1e-9)     # every 1000th step of 1 us
    assert time_[-1] <= t_stop


@pytest.mark.parametrize("module, args, message", [
    ("scripts.probes.power_split", ["--set", "bar"], "--set expects NAME=VALUE, got 'bar'"),
    ("scripts.probes.scan_warm_start", ["--kc", "4", "--scenarios", "stable_flat", "--set", "notch_r=abc"],
     "parameter 'notch_r': unknown name 'abc'"),
])
def test_scripts_report_a_bad_set_without_a_traceback(tmp_path, module, args, message):
    """The scripts in scripts/ run their main through cli.run_guarded: a user's mistake is a
    message and exit 2, as in ``blocksim`` itself."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-m", module, *args, "--out", str(tmp_path)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_errors_at_turns_the_named_errors_into_one_line_and_an_exit_status(capsys):
    """cli.errors_at and cli.run_guarded, the one path of a command's refusals: a named error
    becomes ``WHERE: error: MESSAGE`` (a KeyError's message unquoted, a template applied) with the
    given status; an error it does not name is not a user's mistake and propagates."""
    def failing(exc: Exception, **kw):
        def command() -> int:
            with cli.errors_at("log.h5", KeyError, (OSError, "cannot read: {}"), **kw):
                raise exc
        return command

    assert cli.run_guarded(failing(KeyError("signal 'x' is not in log.h5"))) == 2
    assert capsys.readouterr().err == "log.h5: error: signal 'x' is not in log.h5\n"
    assert cli.run_guarded(failing(OSError("bad signature"), exit_code=1)) == 1
    assert capsys.readouterr().err == "log.h5: error: cannot read: bad signature\n"
    with pytest.raises(ValueError, match="a bug"):
        cli.run_guarded(failing(ValueError("a bug")))
