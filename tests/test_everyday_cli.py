"""The command line of the everyday loop: YAML's boolean words in --set, the compile profile, and
the warning before a run replaces another diagram's log."""
from __future__ import annotations

import os
import re

import h5py
import pytest

import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DUAL = os.path.join(ROOT, "diagrams", "dual_rectifier_pi.yaml")

ONE = """
blocksim: 1
name: {name}
solver: {{method: ode1, dt: 1.0e-3, stop_time: 0.01}}
blocks:
  c: {{type: sources.Constant, params: {{value: {value}}}}}
log: {{signals: [c.y]}}
"""


@pytest.mark.parametrize("word", ["false", "no", "off", "Off", "FALSE", "true", "yes", "On"])
def test_set_takes_yaml_boolean_words(word, capsys):
    assert cli.main(["check", DUAL, "--set", f"filter_on={word}"]) == 0


def test_a_word_that_is_no_boolean_is_an_unknown_name(capsys):
    assert cli.main(["check", DUAL, "--set", "filter_on=maybe"]) == 2
    err = capsys.readouterr().err
    assert "--set: error: parameter 'filter_on': unknown name 'maybe'" in err and "Traceback" not in err


def test_a_boolean_word_is_not_a_number(capsys):
    path = os.path.join(ROOT, "diagrams", "first_order_pi.yaml")
    assert cli.main(["check", path, "--set", "pi.kp=yes"]) == 2
    assert "parameter 'kp' must be a number, got True" in capsys.readouterr().err


def test_compile_profile_names_the_stages(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.yaml").write_text(ONE.format(name="a", value=1.0))
    assert cli.main(["run", "a.yaml", "--out", "a.h5", "--no-progress"]) == 0
    capsys.readouterr()
    assert cli.main(["run", "a.yaml", "--out", "b.h5", "--no-progress", "--compile-profile"]) == 0
    (line,) = [x for x in capsys.readouterr().err.splitlines() if "compile profile" in x]
    m = re.fullmatch(r"a: compile profile \((cache|process)\): load (\S+) s, layout (\S+) s, generate (\S+) s, "
                     r"import (\S+) s; total (\S+) s(?: \((\S+) s since the command started\))?", line)
    assert m, line
    stages = [float(m.group(i)) for i in range(2, 6)]
    assert all(s >= 0 for s in stages) and float(m.group(6)) >= sum(stages) - 0.02


def test_a_run_warns_before_it_replaces_another_diagrams_log(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.yaml").write_text(ONE.format(name="a", value=1.0))
    (tmp_path / "b.yaml").write_text(ONE.format(name="b", value=2.0))
    assert cli.main(["run", "a.yaml", "--out", "out.h5", "--no-progress"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert cli.main(["run", "a.yaml", "--out", "out.h5", "--no-progress"]) == 0      # the same diagram: silent
    assert "warning" not in capsys.readouterr().err
    assert cli.main(["run", "b.yaml", "--out", "out.h5", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "'out.h5': warning: replacing the log of diagram 'a' ('a.yaml') with a run of 'b' ('b.yaml')" in err
    with h5py.File(tmp_path / "out.h5", "r") as fh:                                # the run went on
        assert fh.attrs["diagram_name"] == "b" and fh["signals/c/y"][0] == 2.0
