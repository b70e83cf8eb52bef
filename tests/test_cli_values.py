"""Command-line values are checked before any work (issue 15, class 6), and a closed output
pipe ends a command silently with 141.

Most cases call ``cli.main`` in-process with the diagram loader replaced by one that fails the
test: a value refused by its flag's type never reaches it. A broken pipe and closed standard
streams need a real process (its exit status, its file descriptors).
"""
from __future__ import annotations

import fcntl
import io
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import blocksim
import cli
from blocksim.testing import without_compile_notes

ROOT = Path(__file__).resolve().parents[1]
RC = ROOT / "tests" / "diagrams" / "rc_step.yaml"


@pytest.fixture
def no_work(monkeypatch):
    """Loading a diagram fails the test: the flag must be refused before."""
    def refuse(*args, **kwargs):
        raise AssertionError("a diagram was loaded")
    monkeypatch.setattr(cli, "_load", refuse)
    monkeypatch.setattr(blocksim, "load", refuse)


def _usage_error(capsys, argv: list[str]) -> str:
    """argparse's refusal: exit 2, the usage then one error line; returns that line."""
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "Traceback" not in captured.err
    lines = captured.err.splitlines()
    assert lines[0].startswith("usage: blocksim") and not lines[-1].startswith(" ")
    return lines[-1]


def _command_error(capsys, argv: list[str]) -> str:
    """A CommandError: exit 2, one line on stderr, nothing on stdout; returns the line."""
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "Traceback" not in captured.err
    (line,) = captured.err.splitlines()
    return line


STOP_TIME = "the stop time must be a finite number >= 0 (seconds), got "


@pytest.mark.parametrize("verb", [["run", str(RC)], ["golden", "record", str(RC), "g.h5"]])
@pytest.mark.parametrize("value, message", [
    ("nan", STOP_TIME + "'nan'"), ("inf", STOP_TIME + "'inf'"), ("-inf", STOP_TIME + "'-inf'"),
    ("-1", STOP_TIME + "'-1'"), ("-0.001", STOP_TIME + "'-0.001'"), ("1e999", STOP_TIME + "'1e999'"),
    ("abc", "expects a number, got 'abc'"), ("", "expects a number, got ''"),
])
def test_stop_time_is_refused_before_the_diagram_is_loaded(capsys, no_work, verb, value, message):
    line = _usage_error(capsys, [*verb, f"--stop-time={value}"])
    assert line == f"blocksim {verb[0]}: error: argument --stop-time: {message}"


def test_stop_time_beyond_the_step_limit_is_refused_before_compiling(tmp_path, capsys, monkeypatch):
    """rc_step's dt is 1e-5 s: 1e7 s would be 1e12 steps (the limit), 2e7 s twice that."""
    def no_compile(*args, **kwargs):
        raise AssertionError("compiled")
    monkeypatch.setattr(blocksim.api.Model, "compile", no_compile)
    out = tmp_path / "rc.h5"
    line = _command_error(capsys, ["run", str(RC), "--out", str(out), "--stop-time", "2e7"])
    assert line == ("--stop-time: error: a run to t = 2e+07 s with steps of 1e-05 s would take 2e+12 steps, more "
                    "than the limit of 1e+12: use a larger dt or a shorter stop time")
    assert not out.exists()
    line = _command_error(capsys, ["golden", "record", str(RC), str(tmp_path / "g.h5"), "--stop-time", "1e300"])
    assert line.startswith("--stop-time: error: a run to t = 1e+300 s with steps of 1e-05 s would take 1e+305 steps")


def test_stop_time_zero_runs_one_sample(tmp_path, capsys):
    out = tmp_path / "rc.h5"
    assert cli.main(["run", str(RC), "--out", str(out), "--stop-time", "0", "--no-progress"]) == 0
    assert "to t = 0 s" in capsys.readouterr().out
    with h5py.File(out, "r") as fh:
        np.testing.assert_array_equal(fh["time"][()], [0.0])


SEED = "the seed must be an integer from 0 to 2**64 - 1, got "


@pytest.mark.parametrize("verb", [["run", str(RC)], ["compare", str(RC)], ["train", str(RC)]])
@pytest.mark.parametrize("value, message", [
    ("-1", SEED + "-1"), (str(2**64), SEED + str(2**64)), ("1" * 5000, "expects an integer, got '" + "1" * 200 + "'..."),
    ("1.5", "expects an integer, got '1.5'"), ("0x10", "expects an integer, got '0x10'"),
    ("", "expects an integer, got ''"),
])
def test_seed_is_refused_outside_the_range_of_the_diagram_key(capsys, no_work, verb, value, message):
    line = _usage_error(capsys, [*verb, f"--seed={value}"])
    assert line == f"blocksim {verb[0]}: error: argument --seed: {message}"


def test_the_largest_seed_runs_and_is_kept_in_the_log(tmp_path, capsys):
    out = tmp_path / "rc.h5"
    assert cli.main(["run", str(RC), "--out", str(out), "--seed", str(2**64 - 1), "--no-progress"]) == 0
    assert f"seed {2**64 - 1}" in capsys.readouterr().out
    with h5py.File(out, "r") as fh:
        assert int(fh.attrs["seed"]) == 2**64 - 1


@pytest.mark.parametrize("seed", ["-1", str(2**64), "1.5", "yes"])
def test_the_diagram_seed_key_follows_the_same_rule(tmp_path, capsys, seed):
    path = tmp_path / "d.yaml"
    path.write_text(RC.read_text().replace("name: rc_step", f"name: rc_step\nseed: {seed}"))
    line = _command_error(capsys, ["check", str(path)])
    shown = {"yes": "True"}.get(seed, seed)     # YAML 1.1 reads yes as true
    assert line == f"{path}:4:7: error: 'seed' must be an integer from 0 to 2**64 - 1, got {shown}"


@pytest.mark.parametrize("flag", ["--rtol", "--atol"])
@pytest.mark.parametrize("value, message", [
    ("-1e-6", "a tolerance must be a finite number >= 0, got '-1e-6'"),
    ("nan", "a tolerance must be a finite number >= 0, got 'nan'"),
    ("inf", "a tolerance must be a finite number >= 0, got 'inf'"), ("x", "expects a number, got 'x'"),
])
def test_golden_tolerances_are_finite_and_not_negative(capsys, no_work, flag, value, message):
    line = _usage_error(capsys, ["golden", "record", str(RC), "g.h5", f"{flag}={value}"])
    assert line == f"blocksim golden: error: argument {flag}: {message}"


@pytest.mark.parametrize("flag", ["--rtol=1e-3", "--atol=0", "--stop-time=1"])
def test_golden_compare_refuses_the_flags_of_record(capsys, no_work, flag, tmp_path):
    name = flag.split("=")[0]
    line = _command_error(capsys, ["golden", "compare", str(RC), str(tmp_path / "g.h5"), flag])
    assert line == (f"{name}: error: only for 'golden record': 'golden compare' uses the tolerances, stop time and "
                    "seed recorded in the golden file")


def test_golden_record_with_zero_tolerances_keeps_them(tmp_path, capsys):
    golden = tmp_path / "g.h5"
    assert cli.main(["golden", "record", str(RC), str(golden), "--rtol", "0", "--atol", "0"]) == 0
    assert "(rtol 0, atol 0)" in capsys.readouterr().out
    with h5py.File(golden, "r") as fh:
        assert fh.attrs["golden_rtol"] == 0.0 and fh.attrs["golden_atol"] == 0.0
    assert cli.main(["golden", "compare", str(RC), str(golden)]) == 0     # the same run: bit-identical


@pytest.mark.parametrize("argv, message", [
    (["--episodes=0"], "argument --episodes: expects an integer >= 1, got '0'"),
    (["--episodes=-3"], "argument --episodes: expects an integer >= 1, got '-3'"),
    (["--episodes=2.5"], "argument --episodes: expects an integer, got '2.5'"),
    (["--td3", "actor_lr"], "argument --td3: expects NAME=VALUE, got 'actor_lr'"),
    (["--td3", "=1"], "argument --td3: expects NAME=VALUE, got '=1'"),
    (["--init-linear", "[[1, .nan]]"], "argument --init-linear: expects a matrix like [[1, 0], [0, 2.5]] (rows of "
                                       "equal length, finite numbers), got '[[1, .nan]]'"),
    (["--init-linear", "[[1], [2, 3]]"], "argument --init-linear: expects a matrix like [[1, 0], [0, 2.5]] (rows of "
                                         "equal length, finite numbers), got '[[1], [2, 3]]'"),
    (["--init-linear", "[[1, 2]]", "--from-scratch"], "argument --from-scratch: not allowed with argument "
                                                      "--init-linear"),
    (["--per", "maybe"], "argument --per: invalid choice: 'maybe' (choose from 'on', 'off')"),
])
def test_train_values(capsys, no_work, argv, message):
    assert _usage_error(capsys, ["train", str(RC), *argv]) == f"blocksim train: error: {message}"


@pytest.mark.parametrize("pair, message", [
    ("actor_lr=abc", "actor_lr expects a finite number, got 'abc'"),
    ("actor_lr=.nan", "actor_lr expects a finite number, got '.nan'"),
    ("actor_lr=-1", "invalid TD3Config value(s): actor_lr=-1"),
    ("batch_size=1.5", "batch_size expects an integer, got '1.5'"),
    ("batch_size=0", "invalid TD3Config value(s): batch_size=0"),
    ("hidden=[64, x]", "hidden expects a list of integers, got '[64, x]'"),
    ("adam_betas=[0.9]", "adam_betas expects a list of finite numbers of length 2, got '[0.9]'"),
    ("decay_biases=2", "decay_biases expects true or false, got '2'"),
    ("grad_clip=null", None), ("actor_hidden=[]", None),
    ("seed=-1", "'seed' must be an integer from 0 to 2**64 - 1, got -1"),
    ("nosuch=1", "unknown TD3 hyperparameter 'nosuch'"),
    ("critic_form=square", "critic_form must be one of ('plain', 'advantage'), got 'square'"),
])
def test_train_td3_pairs_follow_the_config_rules(capsys, no_work, monkeypatch, pair, message):
    monkeypatch.setattr(cli, "cmd_train", lambda args: 0)     # past the checks: nothing to train here
    argv = ["train", str(RC), "--td3", pair]
    if message is None:
        assert cli.main(argv) == 0
        return
    assert _command_error(capsys, argv) == f"--td3: error: {message}"


@pytest.mark.parametrize("argv, message", [
    (["--start=nan"], "argument --start: expects a finite time in seconds, got 'nan'"),
    (["--end=inf"], "argument --end: expects a finite time in seconds, got 'inf'"),
    (["--end=x"], "argument --end: expects a number, got 'x'"),
])
def test_plot_times(capsys, no_work, argv, message, tmp_path):
    line = _usage_error(capsys, ["plot", str(tmp_path / "x.h5"), "v.y", "-o", str(tmp_path / "p.png"), *argv])
    assert line == f"blocksim plot: error: {message}"


@pytest.mark.parametrize("start, end", [("2", "1"), ("1", "1")])
def test_plot_start_must_be_before_end(capsys, tmp_path, start, end):
    png = tmp_path / "p.png"
    line = _command_error(capsys, ["plot", str(tmp_path / "x.h5"), "v.y", "-o", str(png), "--start", start,
                                   "--end", end])
    assert line == f"--start: error: the first time to plot must be before --end ({end} s), got {start} s"
    assert not png.exists()


@pytest.mark.parametrize("argv", [["compare", str(RC)], ["metrics", "x.h5"]])
@pytest.mark.parametrize("value", ["0", "1", "nan", "-0.1"])
def test_band(capsys, no_work, argv, value):
    line = _usage_error(capsys, [*argv, f"--band={value}"])
    assert line == (f"blocksim {argv[0]}: error: argument --band: the settling band is a fraction of the reference: "
                    f"0 < band < 1, got '{value}'")


@pytest.mark.parametrize("verb", [["run", str(RC)], ["check", str(RC)], ["graph", str(RC), "-o", "g.dot"],
                                  ["golden", "record", str(RC), "g.h5"], ["compare", str(RC)]])
def test_set_without_a_value(capsys, monkeypatch, verb):
    def refuse(*args, **kwargs):
        raise AssertionError("a diagram was loaded")
    monkeypatch.setattr(blocksim, "load", refuse)
    line = _command_error(capsys, [*verb, "--set", "kp"])
    assert line == "--set: error: --set expects NAME=VALUE, got 'kp'"
    line = _command_error(capsys, [*verb, "--set", "9" * 10_000])
    assert line == "--set: error: --set expects NAME=VALUE, got '" + "9" * 200 + "'..."


@pytest.mark.parametrize("verb", [["run", str(RC)], ["check", str(RC)], ["train", str(RC)]])
@pytest.mark.parametrize("value", ["", " "])
def test_an_empty_scenario_name(capsys, no_work, verb, value):
    line = _usage_error(capsys, [*verb, f"--scenario={value}"])
    assert line == f"blocksim {verb[0]}: error: argument --scenario: expects a scenario name or file, got {value!r}"


def test_long_input_is_cut_in_every_message(capsys, no_work):
    long = "9" * 10_000
    line = _usage_error(capsys, ["run", str(RC), "--stop-time", "x" + long])
    assert line == "blocksim run: error: argument --stop-time: expects a number, got 'x" + "9" * 199 + "'..."
    for argv in (["run", str(RC), "--" + long], ["run", str(RC), "--per", long], ["nosuch" + long]):
        line = _usage_error(capsys, argv)
        assert len(line) < 600 and "9" * 201 not in line


# -- the standard streams --------------------------------------------------------------------------

def _popen(argv: list[str], cwd: Path, unbuffered: bool, **kwargs) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PYTHONUNBUFFERED", None)
    if unbuffered:
        env["PYTHONUNBUFFERED"] = "1"
    return subprocess.Popen([sys.executable, "-m", "cli", *argv], cwd=cwd, env=env, **kwargs)


@pytest.mark.parametrize("unbuffered", [False, True])
@pytest.mark.parametrize("verb", ["blocks", "check", "run"])
def test_a_closed_output_pipe_exits_141_silently(tmp_path, verb, unbuffered):
    """The reader closes the pipe before the command prints (``blocksim blocks | head -0``)."""
    argv = {"blocks": ["blocks"], "check": ["check", str(RC)],
            "run": ["run", str(RC), "--out", str(tmp_path / "rc.h5"), "--no-progress"]}[verb]
    proc = _popen(argv, tmp_path, unbuffered, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=300) == 141
    assert without_compile_notes(err.decode()) == ""     # stderr: at most why it compiled
    if verb == "run":                              # the log was written before the summary
        with h5py.File(tmp_path / "rc.h5", "r") as fh:
            assert fh["time"].shape == (101,) and bool(fh.attrs["complete"])


@pytest.mark.parametrize("unbuffered", [False, True])
def test_a_pipe_closed_after_the_first_line(tmp_path, unbuffered):
    """``blocksim blocks | head -1``: with a pipe of one page the listing (about 20 kB) is still
    being written when the reader has its first line and goes."""
    read_end, write_end = os.pipe()
    fcntl.fcntl(write_end, fcntl.F_SETPIPE_SZ, 4096)
    proc = _popen(["blocks"], tmp_path, unbuffered, stdout=write_end, stderr=subprocess.PIPE)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as reader:
        first = reader.readline()
    err = proc.stderr.read()
    assert proc.wait(timeout=300) == 141
    assert first.split()[0] == b"continuous.Integrator" and err == b""


def _close_in_child(fd: int):
    return lambda: os.close(fd)


def test_a_closed_stdout_drops_the_output_and_keeps_the_log(tmp_path):
    proc = _popen(["run", str(RC), "--out", str(tmp_path / "rc.h5"), "--no-progress"], tmp_path, False,
                  stderr=subprocess.PIPE, preexec_fn=_close_in_child(1))
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0 and err == b""
    with h5py.File(tmp_path / "rc.h5", "r") as fh:     # no print landed in the log file
        np.testing.assert_allclose(fh["signals"]["v"]["y"][()], 1.0 - np.exp(-fh["time"][()] / 1e-3), atol=1e-9)


def test_a_closed_stderr_keeps_the_exit_status_and_stdout_clean(tmp_path):
    proc = _popen(["run", str(tmp_path / "missing.yaml")], tmp_path, False, stdout=subprocess.PIPE,
                  preexec_fn=_close_in_child(2))
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 2 and out == b""         # the error line is not sent to stdout instead
    proc = _popen(["run", str(RC), "--out", str(tmp_path / "rc.h5")], tmp_path, False, stdout=subprocess.PIPE,
                  preexec_fn=_close_in_child(2))       # with the progress bar, which writes to stderr
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0 and out.decode().startswith("rc_step: 500 steps")


class _ClosesAfter(io.TextIOBase):
    """A stdout whose reader goes away after ``lines`` lines."""

    def __init__(self, lines: int):
        self.left = lines
        self.text = ""

    def writable(self) -> bool:
        return True

    def write(self, s: str) -> int:
        if self.left <= 0:
            raise BrokenPipeError(32, "Broken pipe")
        self.left -= s.count("\n")
        self.text += s
        return len(s)


def test_a_pipe_closed_between_prints_ends_the_command_silently(monkeypatch, capsys):
    out = _ClosesAfter(2)
    monkeypatch.setattr(sys, "stdout", out)
    assert cli.main(["check", str(RC)]) == 141
    assert out.text.startswith(f"{RC}: diagram 'rc_step' is valid") and out.text.count("\n") == 2
    assert capsys.readouterr().err == ""


def test_the_metrics_table_does_not_swallow_a_broken_pipe(monkeypatch, capsys):
    """report_metrics turns a failing metric into a warning; a closed pipe is not one."""
    import blocksim.metrics as metrics
    monkeypatch.setattr(metrics, "has_metrics", lambda path: True)
    monkeypatch.setattr(metrics, "compute", lambda path, segments: [])
    monkeypatch.setattr(metrics, "format_table", lambda rows: "a table")
    monkeypatch.setattr(sys, "stdout", _ClosesAfter(0))
    with pytest.raises(BrokenPipeError):
        cli.report_metrics("x.h5")
    assert capsys.readouterr().err == ""
