"""Writes that fail: a file-size limit (``ulimit -f``), a full device, a read-only folder, a
missing folder, a path that is a directory, ``runs/nosuch/../x.h5``. Each is one line naming the
path and the cause, exit 2, no signal and no traceback; the log keeps every chunk flushed before
the failure (checked against the integral of the logged sine), or, when it holds none, the old
file is left as it was. Paths are checked before the compile.

A limit or a mount needs its own process: those cases run the CLI in a subprocess, the file-size
limit through ``preexec_fn`` (RLIMIT_FSIZE), the full device and the read-only folder in a
private mount namespace (``unshare -m``: a tmpfs of a few MB, a read-only bind mount), skipped
where the system does not allow it.
"""
from __future__ import annotations

import errno
import math
import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import cli
from blocksim.testing import without_compile_notes

ROOT = Path(__file__).resolve().parents[1]

# 10^5 base steps a chunk (1 s); the integral of sin(2 pi t) is (1 - cos(2 pi t)) / (2 pi)
SINE = """\
blocksim: 1
name: sine
solver: {method: ode4, dt: 1.0e-5, stop_time: 20}
blocks:
  src: {type: sources.Sine, params: {frequency_hz: 1.0}}
  int: {type: continuous.Integrator}
  n:   {type: sources.Random, params: {seed: 1}}
connections:
  - src.y -> int.u
"""


def cli_process(args, cwd: Path, fsize: int | None = None, wrap: list[str] | None = None,
                timeout: float = 240) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

    def limit():
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
    cmd = [sys.executable, "-m", "cli", *map(str, args)]
    return subprocess.run((wrap or []) + cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
                          preexec_fn=limit)


def check_kept_log(path: Path, rows: int, t_last: float) -> None:
    """The log holds ``rows`` whole samples, the integral of the sine to 1e-9, up to t_last."""
    with h5py.File(path, "r") as fh:
        assert fh.attrs["complete"] == False    # noqa: E712  (a numpy bool)
        t = fh["time"][()]
        y = fh["signals/int/y"][()]
        assert fh["signals/src/y"].shape == fh["signals/n/y"].shape == t.shape == (rows,)
    assert rows > 0 and t[-1] == pytest.approx(t_last, abs=1e-5)
    np.testing.assert_allclose(np.diff(t), 1e-5, rtol=1e-9)
    np.testing.assert_allclose(y, (1 - np.cos(2 * np.pi * t)) / (2 * np.pi), rtol=0, atol=1e-9)


def parse_kept(err: str, path: str, cause: str) -> tuple[int, float]:
    import re
    err = without_compile_notes(err)
    m = re.fullmatch(re.escape(f"{path}: error: cannot write the log: {cause}; the log keeps the ")
                     + r"(\d+) samples up to t = (\S+) s written before\n", err)
    assert m, err
    return int(m.group(1)), float(m.group(2))


@pytest.fixture
def sine(tmp_path) -> Path:
    path = tmp_path / "sine.yaml"
    path.write_text(SINE)
    return path


# -- a file-size limit -----------------------------------------------------------------------------

def test_a_file_size_limit_keeps_the_flushed_chunks(tmp_path, sine):
    res = cli_process(["run", "sine.yaml", "--out", "s.h5", "--no-progress"], tmp_path, fsize=8 * 2**20)
    assert res.returncode == 2, res.stderr          # not 139 (SIGSEGV) nor 153 (SIGXFSZ)
    assert "Traceback" not in res.stderr
    rows, t_last = parse_kept(res.stderr, "s.h5", "File too large")
    assert rows % 100_000 == 0                      # whole chunks only
    check_kept_log(tmp_path / "s.h5", rows, t_last)
    assert os.path.getsize(tmp_path / "s.h5") <= 8 * 2**20


def test_a_limit_below_the_first_chunk_keeps_nothing_and_leaves_the_old_log(tmp_path, sine, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "sine.yaml", "--out", "old.h5", "--stop-time", "0.5", "--no-progress"]) == 0
    capsys.readouterr()
    before = (tmp_path / "old.h5").read_bytes()
    res = cli_process(["run", "sine.yaml", "--out", "old.h5", "--no-progress"], tmp_path,
                      fsize=len(before) + 100_000)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr == "old.h5: error: cannot write the log: File too large; no log was kept (the old file is " \
                         "unchanged)\n"
    assert (tmp_path / "old.h5").read_bytes() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".part")] == []
    res = cli_process(["run", "sine.yaml", "--out", "new.h5", "--no-progress"], tmp_path, fsize=100_000)
    assert (res.returncode, res.stderr) == (2, "new.h5: error: cannot write the log: File too large; no log was "
                                               "kept\n")
    assert not (tmp_path / "new.h5").exists()


def test_a_write_error_in_mid_run_rolls_the_log_back_to_its_last_chunk(tmp_path, sine, monkeypatch):
    """ENOSPC from the system in the middle of a chunk's writes (here: a write past 6 MB), with an
    old log to replace: the new log keeps its whole chunks and replaces it; nothing half written."""
    import blocksim
    from blocksim import h5log
    from blocksim.errors import PathError
    sim = blocksim.load(str(sine)).compile()
    target = tmp_path / "s.h5"
    sim.run(log=target, stop_time=0.2, progress=False)
    real = os.pwrite

    def pwrite(fd, data, offset):
        if offset + len(data) > 6 * 2**20:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data, offset)
    monkeypatch.setattr(h5log.os, "pwrite", pwrite)
    with pytest.raises(PathError) as info:
        sim.run(log=target, progress=False)
    monkeypatch.setattr(h5log.os, "pwrite", real)
    rows, t_last = parse_kept(info.value.format() + "\n", str(target), "No space left on device")
    check_kept_log(target, rows, t_last)
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".part")] == []


# -- a full device, a read-only folder -------------------------------------------------------------

def _unshare(tmp_path: Path, script: str) -> list[str]:
    """``unshare -m sh -c SCRIPT`` (a private mount namespace; SCRIPT runs the command as "$0" "$@")
    when this system allows one, else skip."""
    if shutil.which("unshare") is None or os.geteuid() != 0:
        pytest.skip("needs root and unshare for a private mount namespace")
    probe = subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {tmp_path}"],
                           capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot mount in a private namespace: {probe.stderr.decode().strip()}")
    return ["unshare", "-m", "sh", "-c", script]


def test_a_full_device_keeps_the_flushed_chunks(tmp_path, sine):
    full = tmp_path / "full"
    full.mkdir()
    # the log is read inside the namespace: the 5 MB tmpfs is gone when its process ends
    check = (f"import h5py, sys; f = h5py.File('{full}/s.h5', 'r'); "
             "print(f['time'].shape[0], f['time'][-1], bool(f.attrs['complete']), file=sys.stderr)")
    wrap = _unshare(tmp_path, f'mount -t tmpfs -o size=5m tmpfs {full} && "$0" "$@"; rc=$?; '
                              f'{sys.executable} -c "{check}"; exit $rc')
    res = cli_process(["run", "sine.yaml", "--out", full / "s.h5", "--no-progress"], tmp_path, wrap=wrap)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    first, second = res.stderr.splitlines()
    rows, t_last = parse_kept(first + "\n", str(full / "s.h5"), "No space left on device")
    n, t_end, complete = second.split()
    assert (int(n), float(t_end), complete) == (rows, pytest.approx(t_last), "False")
    assert rows % 100_000 == 0


def test_a_read_only_folder_is_refused_before_the_compile(tmp_path, sine):
    ro = tmp_path / "ro"
    ro.mkdir()
    cache = tmp_path / "cache"
    if os.geteuid() == 0:             # root writes in a 0o555 folder: make it a read-only mount
        wrap = _unshare(tmp_path, f'mount --bind {ro} {ro} && mount -o remount,bind,ro {ro} && exec "$0" "$@"')
        cause = "read-only file system"
    else:
        os.chmod(ro, 0o555)
        wrap, cause = [], "permission denied"
    for out, message in [(ro / "x.h5", f"{ro}/x.h5: error: cannot write in the folder '{ro}': {cause}"),
                         (ro / "sub" / "x.h5", f"{ro}/sub/x.h5: error: cannot create the folder '{ro}/sub': {cause}")]:
        res = cli_process(["run", "sine.yaml", "--out", out], tmp_path,
                          wrap=wrap + ["env", f"BLOCKSIM_CACHE_DIR={cache}"])
        assert (res.returncode, res.stderr) == (2, message + "\n")
    assert not cache.exists() or not any(cache.rglob("*.py"))          # nothing was compiled
    os.chmod(ro, 0o755)


# -- paths that are no place for a file (in-process) ---------------------------------------------------

@pytest.mark.parametrize("out, message", [
    ("adir", "adir: error: is a directory"),
    ("runs/nosuch/../x.h5", "runs/nosuch/../x.h5: error: no such folder 'runs' (a path through '..' needs every "
                            "folder before it to exist)"),
    ("afile/x.h5", "afile/x.h5: error: a folder in the path is a file"),
    ("adir/afile/sub/x.h5", "adir/afile/sub/x.h5: error: a folder in the path is a file"),
    ("/dev/full", "/dev/full: error: is not a regular file (a device, a FIFO or a socket); it is not written to"),
])
def test_no_place_for_a_log(tmp_path, sine, monkeypatch, capsys, out, message):
    from blocksim.api import Model
    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir" / "afile").write_text("x")
    monkeypatch.setattr(Model, "compile", lambda *a, **k: pytest.fail("compiled before the path check"))
    for verb in (["run", "sine.yaml", "--out", out], ["golden", "record", "sine.yaml", out]):
        assert cli.main(verb) == 2
        err = capsys.readouterr().err
        assert err == message + "\n" and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile", "sine.yaml"]


def test_missing_folders_are_created(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "d.yaml").write_text(SINE.replace("stop_time: 20", "stop_time: 0.01"))
    assert cli.main(["run", "d.yaml", "--out", "a/b/c/x.h5"]) == 0
    with h5py.File(tmp_path / "a" / "b" / "c" / "x.h5", "r") as fh:
        assert fh["time"].shape == (1001,) and fh.attrs["complete"]
    assert cli.main(["run", "d.yaml", "--out", "a/./b/../b/y.h5"]) == 0          # through existing folders
    assert (tmp_path / "a" / "b" / "y.h5").is_file()
    assert math.isclose(h5py.File(tmp_path / "a" / "b" / "y.h5", "r")["time"][-1], 0.01)


def test_an_interruption_before_the_first_chunk_leaves_the_old_log(tmp_path, sine, monkeypatch):
    """Ctrl-C before any chunk is flushed: a new log holds its header (0 samples, readable), an
    old log to be replaced stays as it was."""
    import blocksim
    from blocksim import simulation
    sim = blocksim.load(str(sine)).compile()
    sim.run(log=tmp_path / "old.h5", stop_time=0.1, progress=False)
    before = (tmp_path / "old.h5").read_bytes()
    simulation._STOP.set()
    monkeypatch.setattr(simulation._STOP, "clear", lambda: None)     # the request survives the run's start
    try:
        with pytest.raises(simulation.Interrupted) as info:
            sim.run(log=tmp_path / "old.h5", progress=False)
        assert info.value.path is None and (tmp_path / "old.h5").read_bytes() == before
        with pytest.raises(simulation.Interrupted) as info:
            sim.run(log=tmp_path / "new.h5", progress=False)
    finally:
        monkeypatch.undo()
        simulation._STOP.clear()
    assert info.value.path == str(tmp_path / "new.h5") and info.value.rows == 0
    assert h5py.File(tmp_path / "new.h5", "r")["time"].shape == (0,)
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".part")] == []
