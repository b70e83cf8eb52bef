"""blocksim/outputs.py, the one rule of every write: a file is replaced only when it is of the
kind the command writes and none of the command's inputs, by a temporary file renamed over it;
and the log file templates (only {name} and {scenario}, the result a name the file system holds).

Each case runs the CLI in-process (``cli.main``) and checks the exit status, the one line on
stderr, that no traceback is printed, and what is on disk: the refused target byte for byte as it
was, no temporary file left beside it, a replaced log readable with the new run's values.
"""
from __future__ import annotations

import os
import shutil
import stat
from pathlib import Path

import h5py
import numpy as np
import pytest

import cli
from blocksim import outputs
from blocksim.errors import PathError
from test_cli import DEMO as CLI_DEMO

ROOT = Path(__file__).resolve().parents[1]

# test_cli's demo (constant 3 through a Gain k, a Ramp of slope 1 integrated: t^2/2, values known
# by hand), with room for log keys (LOGFILE)
DEMO = CLI_DEMO.replace("log: {signals: [g.y, i.y]}", "log: {signals: [g.y, i.y]LOGFILE}")
assert "LOGFILE" in DEMO

SCENARIO = """\
blocksim_scenario: 1
name: triple
stop_time: 0.5
parameters: {k: 3.0}
"""

PNG = b"\x89PNG\r\n\x1a\n"


def main(capsys, *args: str) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str, prefix: str) -> None:
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith(prefix), err


def no_temporaries(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".part")]


@pytest.fixture
def demo(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "demo.yaml"
    path.write_text(DEMO.replace("LOGFILE", ""))
    return path


# -- what a run may replace --------------------------------------------------------------------------

def test_a_run_never_replaces_its_diagram_nor_a_file_of_another_kind(demo, tmp_path, capsys):
    text = tmp_path / "notes.txt"
    text.write_text("my notes\n")
    png = tmp_path / "fig.png"
    png.write_bytes(PNG + b"pixels")
    foreign = tmp_path / "foreign.h5"            # HDF5, but not a blocksim log
    with h5py.File(foreign, "w") as fh:
        fh["x"] = [1.0, 2.0]
    before = {p: p.read_bytes() for p in (demo, text, png, foreign)}
    code, _, err = main(capsys, "run", "demo.yaml", "--out", "demo.yaml")
    assert code == 2
    one_line(err, "demo.yaml: error: is an input of this command (the diagram); it is not replaced")
    for target in ("notes.txt", "fig.png", "foreign.h5"):
        code, _, err = main(capsys, "run", "demo.yaml", "--out", target)
        assert code == 2
        one_line(err, f"{target}: error: exists and is not a blocksim log (an HDF5 file with a blocksim_version "
                      "attribute); it is not replaced")
    assert {p: p.read_bytes() for p in before} == before
    no_temporaries(tmp_path)


def test_included_and_scenario_files_are_inputs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    shutil.copy(ROOT / "diagrams" / "dc_motor_pi.yaml", tmp_path)
    shutil.copytree(ROOT / "diagrams" / "lib", tmp_path / "lib")
    sub = tmp_path / "lib" / "pi_controller.yaml"
    before = sub.read_bytes()
    code, _, err = main(capsys, "run", "dc_motor_pi.yaml", "--out", "lib/pi_controller.yaml")
    assert code == 2
    one_line(err, "lib/pi_controller.yaml: error: is an input of this command (a file the diagram includes); it is not "
                  "replaced")
    assert sub.read_bytes() == before
    (tmp_path / "demo.yaml").write_text(DEMO.replace("LOGFILE", ""))
    (tmp_path / "triple.yaml").write_text(SCENARIO)
    code, _, err = main(capsys, "run", "demo.yaml", "--scenario", "triple.yaml", "--out", "triple.yaml")
    assert code == 2
    one_line(err, "triple.yaml: error: is an input of this command (a file the diagram includes)")
    assert (tmp_path / "triple.yaml").read_text() == SCENARIO


def test_a_policy_a_diagram_names_is_one_of_its_inputs():
    import blocksim
    from blocksim.simulation import input_files
    model = blocksim.load(str(ROOT / "diagrams" / "single_rectifier_drl.yaml"))
    found = dict(input_files(model))
    policies = [p for p, what in found.items() if what.startswith("the file of parameter")]
    assert policies and all(p.endswith(".npz") and os.path.isfile(p) for p in policies)
    assert found[os.path.abspath(ROOT / "diagrams" / "single_rectifier_drl.yaml")] == "the diagram"
    with pytest.raises(PathError, match=r"is an input of this command \(the file of parameter .*\); it is not replaced"):
        outputs.check_target(policies[0], outputs.LOG, input_files(model))


def test_a_log_replaces_an_earlier_log_keeping_its_mode_and_an_empty_file(demo, tmp_path, capsys):
    assert main(capsys, "run", "demo.yaml", "--out", "d.h5")[0] == 0
    os.chmod(tmp_path / "d.h5", 0o640)
    code, _, err = main(capsys, "run", "demo.yaml", "--out", "d.h5", "--set", "k=5")
    assert code == 0, err
    with h5py.File(tmp_path / "d.h5", "r") as fh:
        assert fh.attrs["complete"] and fh["time"].shape == (101,)
        np.testing.assert_array_equal(fh["signals/g/y"][()], 15.0)       # the new run's 3 k, k = 5
    assert stat.S_IMODE(os.stat(tmp_path / "d.h5").st_mode) == 0o640
    (tmp_path / "empty.h5").write_bytes(b"")                            # nothing to lose
    assert main(capsys, "run", "demo.yaml", "--out", "empty.h5")[0] == 0
    assert h5py.File(tmp_path / "empty.h5", "r")["time"].shape == (101,)
    no_temporaries(tmp_path)


def test_a_new_log_is_readable_while_it_is_written_an_old_one_until_the_rename(demo, tmp_path, monkeypatch):
    """A new log is created at its own name; an existing one is written beside it and renamed:
    during the run the target is the old log, whole."""
    import blocksim
    from blocksim import h5log
    sim = blocksim.load("demo.yaml").compile()
    seen = []
    real_append = h5log.H5Log.append

    def spy(self, block):
        real_append(self, block)
        seen.append((self.staged.write_path == self.path, h5log.read_log(self.path)[0].size))
    monkeypatch.setattr(h5log.H5Log, "append", spy)
    sim.run(log="x.h5", progress=False)
    # one chunk of 100 steps, then the row at t = 1 s: each readable at x.h5 as soon as it is flushed
    assert seen == [(True, 100), (True, 101)]
    seen.clear()
    sim.run(log="x.h5", stop_time=0.5, progress=False)
    assert seen == [(False, 101), (False, 101)]              # the old log, whole, until the rename
    assert h5log.read_log("x.h5")[0].size == 51
    no_temporaries(tmp_path)


# -- figures and other outputs ---------------------------------------------------------------------

@pytest.fixture
def log(demo, capsys) -> Path:
    assert main(capsys, "run", "demo.yaml", "--out", "d.h5")[0] == 0
    return demo.parent / "d.h5"


def test_plot_writes_only_figures_of_its_format_and_never_its_log(log, tmp_path, capsys):
    shutil.copy(log, tmp_path / "log.png")          # a log named like a figure: the input rule decides
    before = (tmp_path / "log.png").read_bytes()
    code, _, err = main(capsys, "plot", "log.png", "g.y", "-o", "log.png")
    assert code == 2
    one_line(err, "log.png: error: is an input of this command (the log being plotted); it is not replaced")
    assert (tmp_path / "log.png").read_bytes() == before
    (tmp_path / "doc.pdf").write_bytes(b"%PDF-1.4 my paper")
    (tmp_path / "doc.png").write_bytes(b"%PDF-1.4 my paper")
    code, _, err = main(capsys, "plot", "d.h5", "g.y", "-o", "doc.png")
    assert code == 2
    one_line(err, "doc.png: error: exists and is not a PNG image; it is not replaced")
    assert (tmp_path / "doc.png").read_bytes() == b"%PDF-1.4 my paper"
    for args, message in [(["-o", "x.xyz"], "x.xyz: error: unknown figure format '.xyz' (the formats are: "),
                          (["-o", "noext"], "noext: error: the figure's name needs an extension that names its format"),
                          (["-o", "nodir/x.png"], "nodir/x.png: error: no such folder 'nodir'")]:
        code, _, err = main(capsys, "plot", "d.h5", "g.y", *args)
        assert code == 2
        one_line(err, message)
    assert not (tmp_path / "nodir").exists() and not (tmp_path / "x.xyz").exists()
    # a file of the figure's format is the kind it writes (the rule is the format's signature)
    assert main(capsys, "plot", "d.h5", "g.y", "-o", "doc.pdf", "--end", "0.5")[0] == 0
    assert (tmp_path / "doc.pdf").read_bytes()[:5] == b"%PDF-" and (tmp_path / "doc.pdf").stat().st_size > 1000
    code, _, err = main(capsys, "plot", "d.h5", "g.y", "-o", "new.pdf")
    assert code == 0, err
    assert (tmp_path / "new.pdf").read_bytes()[:5] == b"%PDF-"
    (tmp_path / "old.png").write_bytes(PNG + b"an older plot")
    assert main(capsys, "plot", "d.h5", "i.y", "-o", "old.png")[0] == 0
    data = (tmp_path / "old.png").read_bytes()
    assert data[:8] == PNG and len(data) > 1000
    no_temporaries(tmp_path)


def test_graph_and_blocks_replace_only_their_own_kind(demo, tmp_path, capsys):
    (tmp_path / "notes.dot").write_text("my notes, not a graph\n")
    code, _, err = main(capsys, "graph", "demo.yaml", "-o", "notes.dot")
    assert code == 2
    one_line(err, "notes.dot: error: exists and is not a Graphviz DOT file; it is not replaced")
    assert (tmp_path / "notes.dot").read_text() == "my notes, not a graph\n"
    assert main(capsys, "graph", "demo.yaml", "-o", "g.dot")[0] == 0
    assert main(capsys, "graph", "demo.yaml", "-o", "g.dot")[0] == 0            # its own kind: replaced
    assert (tmp_path / "g.dot").read_text().startswith('digraph "demo"')
    readme = tmp_path / "README.md"
    readme.write_text("# my project\n")
    code, _, err = main(capsys, "blocks", "--markdown", "README.md")
    assert code == 2
    one_line(err, "README.md: error: exists and is not a block reference written by 'blocksim blocks --markdown'")
    assert readme.read_text() == "# my project\n"
    assert main(capsys, "blocks", "--markdown", "ref/blocks.md")[0] == 0        # the folder is created
    assert main(capsys, "blocks", "--markdown", "ref/blocks.md")[0] == 0        # and its own kind replaced
    assert "## math.Gain" in (tmp_path / "ref" / "blocks.md").read_text()
    code, _, err = main(capsys, "blocks", "--markdown", "ref")
    assert code == 2
    one_line(err, "ref: error: is a directory")
    no_temporaries(tmp_path)
    no_temporaries(tmp_path / "ref")


def test_compare_checks_its_folder_logs_and_figure_before_running(tmp_path, monkeypatch, capsys):
    from blocksim import simulation
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.yaml").write_text(DEMO.replace("LOGFILE", ""))
    (tmp_path / "b.yaml").write_text(DEMO.replace("LOGFILE", ""))
    (tmp_path / "c.yaml").write_text(DEMO.replace("LOGFILE", "").replace("name: demo", "name: other"))
    ran = []
    monkeypatch.setattr(simulation.Simulation, "run", lambda *a, **k: ran.append(1))
    (tmp_path / "afile").write_text("x")
    code, _, err = main(capsys, "compare", "a.yaml", "c.yaml", "--out", "afile")
    assert code == 2
    one_line(err, "afile: error: is not a folder")
    code, _, err = main(capsys, "compare", "a.yaml", "b.yaml", "--out", "cmp")
    assert code == 2
    one_line(err, "cmp/demo-default.h5: error: would be the log of two of the compared diagrams")
    code, _, err = main(capsys, "compare", "a.yaml", "c.yaml", "--out", "cmp", "-o", "a.yaml")
    assert code == 2
    one_line(err, "a.yaml: error: unknown figure format '.yaml'")
    (tmp_path / "a.png").write_bytes(b"not a png")
    code, _, err = main(capsys, "compare", "a.yaml", "c.yaml", "--out", "cmp", "-o", "a.png")
    assert code == 2
    one_line(err, "a.png: error: exists and is not a PNG image")
    assert ran == [] and not (tmp_path / "cmp").exists()


# -- the rules, one by one -------------------------------------------------------------------------

def test_check_target_causes(tmp_path):
    (tmp_path / "f").write_text("x")
    (tmp_path / "d").mkdir()
    cases = [
        (tmp_path / "d", "is a directory"),
        (tmp_path / "f" / "x.h5", "a folder in the path is a file"),
        (tmp_path / "nosuch" / ".." / "x.h5", "no such folder"),
        (tmp_path / ("n" * 300 + ".h5"), "has 303 bytes; the file system allows"),
        (str(tmp_path / "a") + "\0b.h5", "the path contains a NUL character"),
        ("/dev/null", "is not a regular file"),
    ]
    for path, cause in cases:
        with pytest.raises(PathError, match=cause) as info:
            outputs.check_target(str(path), outputs.LOG)
        assert len(info.value.format()) < 600            # the path and its parts are quoted cut
    deep = os.path.join(str(tmp_path), *(["d" * 200] * 25), "x.h5")
    with pytest.raises(PathError, match="the path has .* bytes; the system allows 4095"):
        outputs.check_target(deep, outputs.LOG)
    # a missing folder is fine (it is created when the file is written), unless creating it is refused
    assert outputs.check_target(str(tmp_path / "new" / "sub" / "x.h5"), outputs.LOG)
    with pytest.raises(PathError, match="no such folder 'new'"):
        outputs.check_target("new/x.png", outputs.FIGURES["png"], create_folder=False)
    assert not (tmp_path / "new").exists()


def test_write_file_leaves_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "blocks.md"
    outputs.write_file(target, outputs.BLOCK_REFERENCE, "# Block reference\n\nGenerated by `blocksim blocks "
                                                        "--markdown`; v1\n")
    before = target.read_bytes()

    def failing(tmp):
        Path(tmp).write_text("half")
        raise OSError(28, "No space left on device")
    with pytest.raises(PathError) as info:
        outputs.write_file(target, outputs.BLOCK_REFERENCE, failing)
    assert info.value.format() == f"{target}: error: cannot write: No space left on device"
    assert target.read_bytes() == before
    no_temporaries(tmp_path)


# -- log file templates ---------------------------------------------------------------------------

@pytest.mark.parametrize("template, message", [
    ("runs/{nosuch}.h5", "unknown field '{nosuch}' in 'runs/{nosuch}.h5' (the fields are: {name}, {scenario})"),
    ("runs/{name.__class__}.h5", "unknown field '{name.__class__}'"),
    ("runs/{name[0]}.h5", "unknown field '{name[0]}'"),
    ("runs/{0}.h5", "unknown field '{0}'"),
    ("runs/{}.h5", "unknown field '{}'"),
    ("runs/{name!r}.h5", "field '{name}' in 'runs/{name!r}.h5' has a conversion or format spec"),
    ("runs/{name:>300}.h5", "field '{name}' in 'runs/{name:>300}.h5' has a conversion or format spec"),
    ("runs/{name", "bad template 'runs/{name': expected '}' before end of string"),
    ("runs/}.h5", "bad template 'runs/}.h5': Single '}' encountered"),
])
def test_a_bad_template_is_an_error_at_the_log_file_value(tmp_path, monkeypatch, capsys, template, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.yaml").write_text(DEMO.replace("LOGFILE", f', file: "{template}"'))
    code, _, err = main(capsys, "check", "t.yaml")
    assert code == 2
    one_line(err, f"t.yaml:14:34: error: log 'file': {message}")


def test_templates_fill_name_and_scenario_and_their_result_is_checked(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.yaml").write_text(DEMO.replace("LOGFILE", ', file: "out/{name}-{scenario}-{{x}}.h5"'))
    (tmp_path / "triple.yaml").write_text(SCENARIO)
    code, out, err = main(capsys, "run", "t.yaml", "--scenario", "triple.yaml")
    assert code == 0, err
    assert "log: out/demo-triple-{x}.h5" in out
    assert h5py.File(tmp_path / "out" / "demo-triple-{x}.h5", "r")["time"].shape == (51,)
    # a name that would choose folders, or one longer than the file system allows
    (tmp_path / "evil.yaml").write_text(DEMO.replace("LOGFILE", "").replace("name: demo", 'name: "../../evil"'))
    code, _, err = main(capsys, "run", "evil.yaml")
    assert code == 2
    one_line(err, "evil.yaml:1:1: error: log 'file': the name '../../evil' is not a plain file name")
    (tmp_path / "long.yaml").write_text(DEMO.replace("LOGFILE", "").replace("name: demo", "name: " + "x" * 300))
    code, _, err = main(capsys, "run", "long.yaml")
    assert code == 2 and "has 303 bytes; the file system allows 255" in err and "Traceback" not in err
    assert len(err) < 700                                      # the 300-character name is quoted cut
    assert not (tmp_path / "runs").exists()


def test_format_template_unit():
    assert outputs.format_template("runs/{name}-{scenario}.h5", name="a", scenario="b") == "runs/a-b.h5"
    assert outputs.format_template("{{name}}", name="a", scenario="b") == "{name}"
    for bad in ("{name.upper}", "{scenario!s}", "{name:10}", "{x}"):
        with pytest.raises(ValueError):
            outputs.format_template(bad, name="a", scenario="b")
    for value in ("a/b", "..", ".", "a\0b"):
        with pytest.raises(ValueError, match="not a plain file name"):
            outputs.format_template("{name}.h5", name=value, scenario="s")


def test_the_trainer_replaces_only_its_own_files(tmp_path):
    """Checked before the diagram is even read: a folder that is a file, a training.csv that is
    someone's data, the diagram itself under one of the trainer's names; nothing is written."""
    pytest.importorskip("torch")
    from controllers.learning.train import Trainer
    (tmp_path / "afile").write_text("x")
    with pytest.raises(PathError, match="afile: error: is not a folder"):
        Trainer(str(tmp_path / "d.yaml"), str(tmp_path / "afile"))
    out = tmp_path / "o"
    out.mkdir()
    (out / "training.csv").write_text("my measurements\n")
    with pytest.raises(PathError) as info:
        Trainer(str(tmp_path / "d.yaml"), str(out))
    assert info.value.format() == (f"{out}/training.csv: error: exists and is not training curves written by "
                                   "blocksim train (CSV); it is not replaced (remove it or choose another name)")
    (out / "training.csv").unlink()
    (out / "policy.npz").write_text("blocksim: 1\n")
    with pytest.raises(PathError, match=r"policy.npz: error: is an input of this command \(the diagram\)"):
        Trainer(str(out / "policy.npz"), str(out))
    assert sorted(p.name for p in out.iterdir()) == ["policy.npz"]
    assert (out / "policy.npz").read_text() == "blocksim: 1\n"
