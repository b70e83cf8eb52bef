"""``blocksim compare DIAGRAM --variant NAME --set ... --variant NAME --set ...``: variants of one
diagram give the numbers of the same diagrams written as two files (and those of the DC motor loop
solved with the matrix exponential, tests/test_compare.py); each ``--set`` belongs to the variant
before it, or to every variant before the first; the rows, traces and logs are named by variant;
a bad ``--variant`` is refused before any run."""
from __future__ import annotations

import json
import os
import re

import h5py
import numpy as np
import pytest

import cli
from blocksim.compare import format_table, run_compare
from test_compare import LOAD_S, REF, STEP_S, H, _motor_loop, _settling

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MOTOR = os.path.join(ROOT, "diagrams", "dc_motor_pi.yaml")
KEYS = ("sigma_pct", "settling_s", "pp", "peak_dev", "iae")


def test_variants_give_the_numbers_of_two_files_and_of_the_exact_loop(tmp_path):
    with open(MOTOR, encoding="utf-8") as fh:
        text = fh.read()
    copy = tmp_path / "dc_motor_pi_kp3.yaml"            # the two-file form, as tests/test_compare.py writes it
    copy.write_text(text.replace("kp: 1.5", "kp: 3").replace("name: dc_motor_pi", "name: dc_motor_pi_kp3")
                    .replace("file: lib/", f"file: {os.path.join(ROOT, 'diagrams', 'lib')}/"))
    common = {"speed_ref_rad_s": REF}
    files = run_compare([MOTOR, str(copy)], None, str(tmp_path / "files"), overrides=common)
    variants = run_compare([MOTOR], None, str(tmp_path / "variants"), overrides=common,
                           variants=[("slow", {"ctrl.kp": "1.5"}), ("fast", {"ctrl.kp": "3"})])
    assert [r["diagram"] for r in variants] == ["slow", "fast"]
    assert [r["variant_overrides"] for r in variants] == [{"ctrl.kp": "1.5"}, {"ctrl.kp": "3"}]
    for by_file, by_variant in zip(files, variants):
        for key in KEYS:
            assert by_variant[key] == pytest.approx(by_file[key], rel=1e-12, abs=1e-15), key
    for row, kp in zip(variants, (1.5, 3.0)):                # and against the loop solved exactly
        t, w, r, _u = _motor_loop(kp)
        sigma = max((w[(t >= a) & (t < b)].max() - REF) / REF * 100 for a, b in ((STEP_S, LOAD_S), (LOAD_S, 2.01)))
        settle = max(_settling(t, w, STEP_S, LOAD_S, 0.02), _settling(t, w, LOAD_S, 2.0 + H, 0.02))
        after = t >= LOAD_S
        assert row["sigma_pct"] == pytest.approx(sigma, abs=1e-4)
        assert row["settling_s"] == pytest.approx(settle, abs=1e-5)
        assert row["peak_dev"] == pytest.approx(np.abs(w - r)[after].max(), rel=1e-5)
        assert row["iae"] == pytest.approx(np.abs(w - r)[after].sum() * H, rel=1e-5)
    # each variant's log is named by it and records the overrides it ran with
    for row, kp in zip(variants, ("1.5", "3")):
        assert os.path.basename(row["h5"]) == f"dc_motor_pi-{row['variant']}-default.h5"
        with h5py.File(row["h5"], "r") as fh:
            assert json.loads(fh.attrs["overrides"]) == {"speed_ref_rad_s": str(REF), "ctrl.kp": kp}
    table = format_table(variants)
    assert table.splitlines()[0].startswith("variant ") and [line.split()[0] for line in table.splitlines()[2:]] == [
        "slow", "fast"]


# a small diagram with a metrics section: y = the gain k times a 3600 V sine-on-bias (fast to run)
SMALL = """\
blocksim: 1
name: small
solver: {method: ode4, dt: 1.0e-4, stop_time: 0.2}
parameters: {amp: 20.0, k: 1.0}
blocks:
  wave: {type: sources.Sine, params: {amplitude: amp, frequency_hz: 100, bias: 3600}}
  gain: {type: math.Gain, params: {k: k}}
connections:
  - wave.y -> gain.u
log:
  signals: [{signal: gain.y, unit: V}]
metrics:
  signal: gain.y
  reference: 3600
  segments: [{name: a, start: 0.0, end: 0.1}, {name: b, start: 0.1, end: 0.2}]
"""


def test_cli_sets_before_the_first_variant_apply_to_all(tmp_path, capsys):
    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    code = cli.main(["compare", str(path), "--out", str(tmp_path / "o"), "--set", "amp=10", "--variant", "base",
                     "--variant", "big", "--set", "amp=30", "--set", "k=1.0", "--markdown"])
    out, err = capsys.readouterr()
    assert code == 0, err
    lines = out.splitlines()
    assert lines[1].startswith("| variant | ")

    def cells(line: str) -> list[str]:                       # a Markdown row; '\|' is a '|' in a cell
        return [c.strip() for c in re.split(r"(?<!\\)\|", line)]

    rows = {cells(line)[1]: cells(line) for line in lines if line.startswith(("| base", "| big"))}
    # the peak deviation after the first segment is the amplitude: 10 (common), 30 (its own, over the common)
    peak = cells(lines[1]).index("peak \\|y − r\\| (V)")        # the unit comes from the log entry
    assert float(rows["base"][peak]) == pytest.approx(10.0, rel=1e-4)
    assert float(rows["big"][peak]) == pytest.approx(30.0, rel=1e-4)
    assert os.path.isfile(tmp_path / "o" / "small-base-default.h5")
    assert os.path.isfile(tmp_path / "o" / "compare-default.png")
    assert "figure: " in out


@pytest.mark.parametrize("argv, message", [
    (["--variant"], "blocksim compare: error: argument --variant: expected one argument"),
    (["--variant", "a", "--variant", "a"], "blocksim compare: error: argument --variant: variant 'a' is given twice"),
    (["--variant", "a/b"], "blocksim compare: error: argument --variant: expects a name of 1 to 64 letters"),
    (["--variant", "-x"], "blocksim compare: error: argument --variant: expected one argument"),
    (["--variant", ".hidden"], "blocksim compare: error: argument --variant: expects a name of 1 to 64 letters"),
    (["{other}", "--variant", "a"], "--variant: error: variants are of one diagram: give one DIAGRAM with --variant, "
                                    "not 2"),
    (["--variant", "a", "--set", "nope"], "--set: error: --set expects NAME=VALUE, got 'nope'"),
])
def test_bad_variants_are_refused_before_any_run(tmp_path, capsys, argv, message):
    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    argv = [a.format(other=str(path)) for a in argv]
    try:
        code = cli.main(["compare", str(path), *argv, "--out", str(tmp_path / "o")])
    except SystemExit as exc:                 # argparse's refusal
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and err.splitlines()[-1].startswith(message), err
    assert "Traceback" not in err
    assert not os.path.exists(tmp_path / "o")
