"""HDF5 logs: ``/time`` and ``/signals/<block path>/<port>``, chunked, compressed, resizable,
flushed after every chunk so that a file is readable after a crash or Ctrl-C.

Writing (:class:`H5Log`) goes through :mod:`blocksim.outputs`: an existing file is replaced only
when it is a blocksim log and none of the run's inputs, by a temporary file renamed over it at the
end (whether the run completed or not: the old log is replaced only by a readable one); a new log
is created at its own name, so that it can be read while it is written. The bytes go through
:class:`_Journal`, which remembers what each chunk overwrites: when a write fails (a full device,
a file-size limit), the file is rolled back to its last flushed chunk, which stays readable.

Reading (:func:`open_log`, :func:`read_log`) is the one reader of logs that every verb uses
(metrics, plot, golden, compare and the Python API); a file that is missing, a directory, empty,
not HDF5, damaged or truncated, or not a blocksim log, and a signal the log lacks, are each a
:class:`~blocksim.errors.PathError` with one message.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import stat
from typing import Any

import h5py
import numpy as np

from . import outputs
from .errors import PathError
from .limits import max_memory_log_bytes
from .outputs import quote
from .version import __version__


#: The HDF5 file format of a log: the 1.10 one, whose metadata carries checksums (with the
#: Fletcher-32 filter on every dataset's chunks a damaged log is reported, not misread), and
#: which every HDF5 since 1.10 reads.
LIBVER = ("v110", "v110")


class MissingSignal(PathError):
    """A signal the log does not hold (the message names the ones it has)."""


class _Journal:
    """A file for h5py's ``fileobj`` driver that can go back to its last :meth:`commit`.

    Between commits it keeps the bytes each write overwrites inside the committed file; a write
    that fails (EFBIG past ``ulimit -f``, ENOSPC, EIO) restores them and truncates the file to its
    committed size, so the file on disk is the one of the last flush: a readable log. From then on
    writes go to memory only (HDF5 sees every write succeed, which keeps the library out of its
    error paths: closing an HDF5 file after a failed write can crash the process), and
    :attr:`failed` holds the error."""

    def __init__(self, fd: int):
        self.fd = fd
        self.pos = 0
        self.base = 0                    # the size at the last commit
        self.undo: list[tuple[int, bytes]] = []
        self.failed: OSError | None = None
        self.overlay: list[tuple[int, bytes]] = []   # writes after a failure, kept for reads

    # the file-object protocol h5py's fileobj driver uses
    def seek(self, offset: int, whence: int = 0) -> int:
        if whence == 0:
            self.pos = offset
        elif whence == 1:
            self.pos += offset
        else:
            self.pos = self._size() + offset
        return self.pos

    def tell(self) -> int:
        return self.pos

    def _size(self) -> int:
        end = os.fstat(self.fd).st_size
        for off, data in self.overlay:
            end = max(end, off + len(data))
        return end

    def readinto(self, buf) -> int:
        view = memoryview(buf).cast("B")
        n = len(view)
        data = os.pread(self.fd, n, self.pos)
        view[:len(data)] = data
        got = len(data)
        for off, piece in self.overlay:
            lo, hi = max(off, self.pos), min(off + len(piece), self.pos + n)
            if lo < hi:
                if lo - self.pos > got:
                    view[got:lo - self.pos] = bytes(lo - self.pos - got)
                view[lo - self.pos:hi - self.pos] = piece[lo - off:hi - off]
                got = max(got, hi - self.pos)
        self.pos += got
        return got

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            n = max(self._size() - self.pos, 0)
        buf = bytearray(n)
        got = self.readinto(buf)
        return bytes(buf[:got])

    def write(self, data) -> int:
        data = bytes(data)
        n = len(data)
        if self.failed is None:
            try:
                if self.pos < self.base:
                    self.undo.append((self.pos, os.pread(self.fd, min(n, self.base - self.pos), self.pos)))
                done = 0
                while done < n:
                    done += os.pwrite(self.fd, data[done:], self.pos + done)
            except OSError as exc:
                self._fail(exc)
        if self.failed is not None:
            self.overlay.append((self.pos, data))
        self.pos += n
        return n

    def truncate(self, size: int | None = None) -> int:
        size = self.pos if size is None else size
        if self.failed is None:
            try:
                if size < self.base:
                    self.undo.append((size, os.pread(self.fd, self.base - size, size)))
                os.ftruncate(self.fd, size)
            except OSError as exc:
                self._fail(exc)
        return size

    def flush(self) -> None:
        pass

    # commit and roll back
    def commit(self) -> None:
        """The file as it is now is the one to come back to."""
        if self.failed is None:
            self.base = os.fstat(self.fd).st_size
            self.undo.clear()

    def _fail(self, exc: OSError) -> None:
        self.failed = exc
        try:
            for off, data in reversed(self.undo):
                os.pwrite(self.fd, data, off)
            os.ftruncate(self.fd, self.base)
        except OSError:
            pass                          # the check after closing tells whether the file is readable
        self.undo.clear()


class H5Log:
    """Append-only writer for one run's log.

    ``inputs``: the run's input files (never replaced); ``attrs``: more root attributes (a golden's
    tolerances). A write that fails raises a :class:`~blocksim.errors.PathError` that says what
    the file keeps (its chunks up to the failure, when the file could be rolled back to them)."""

    def __init__(self, path: str, layout, seed: int, stop_time: float, decimation: int,
                 overrides: dict[str, Any] | None = None, inputs=(), attrs: dict[str, Any] | None = None):
        self.path = os.fspath(path)
        self.rows = 0
        self.t_last: float | None = None
        self.error: PathError | None = None
        self.kept_old = False                 # closed unfinished with no sample: the old log was kept
        self.staged = outputs.Staged(self.path, outputs.LOG, inputs, in_place_if_new=True)
        self.journal = _Journal(self.staged.fd)
        try:
            self.file = h5py.File(self.journal, "w", libver=LIBVER)
            self._layout(layout, seed, stop_time, decimation, overrides, attrs)
        except BaseException:
            self.abandon()
            raise
        self._flush()

    def _layout(self, layout, seed, stop_time, decimation, overrides, more) -> None:
        model = layout.model
        self.widths = [s.sig[1] - s.sig[0] for s in layout.log_signals]
        attrs = self.file.attrs
        attrs["diagram_name"] = model.name
        attrs["diagram_file"] = model.file
        attrs["diagram_text"] = model.text
        attrs["diagram_sha256"] = hashlib.sha256(model.text.encode()).hexdigest()
        attrs["structure_sha256"] = model.structure_hash()
        attrs["included_files"] = json.dumps({k: v for k, v in model.texts.items() if v is not model.text})
        attrs["solver"] = layout.method
        attrs["dt"] = layout.dt
        attrs["stop_time"] = float(stop_time)
        attrs["seed"] = int(seed)
        attrs["decimation"] = int(decimation)
        attrs["blocksim_version"] = __version__
        attrs["overrides"] = json.dumps({k: str(v) for k, v in (overrides or {}).items()})
        attrs["metrics"] = json.dumps(getattr(model, "metrics", {}) or {})
        attrs["plots"] = json.dumps(getattr(model, "plots", {}) or {})
        scen = getattr(model, "scenario", None)
        attrs["scenario"] = json.dumps(scen or {})
        attrs["complete"] = False
        for key, value in (more or {}).items():
            attrs[key] = value
        chunk_rows = 4096
        self.time = self.file.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8",
                                             chunks=(chunk_rows,), compression="gzip", compression_opts=4,
                                             fletcher32=True)
        self.time.attrs["unit"] = "s"
        self.time.attrs["decimation"] = int(decimation)
        group = self.file.require_group("signals")
        self.datasets = []
        for s, w in zip(layout.log_signals, self.widths):
            shape, maxshape, chunks = ((0,), (None,), (chunk_rows,)) if w == 1 else \
                ((0, w), (None, w), (max(1, chunk_rows // w), w))
            ds = group.create_dataset(s.name, shape=shape, maxshape=maxshape, dtype="f8", chunks=chunks,
                                      compression="gzip", compression_opts=4, shuffle=True, fletcher32=True)
            ds.attrs["unit"] = s.unit
            ds.attrs["decimation"] = int(decimation)
            ds.attrs["sample_time"] = s.rate
            ds.attrs["signal"] = s.signal                 # the name as written: 'sub/pi.y'
            ds.attrs["label"] = s.label or s.signal       # what the signal is: 'DC-link voltage'
            self.datasets.append(ds)

    def _flush(self) -> None:
        """Flush to disk and make it the state a failure goes back to; PathError when a write failed."""
        self.file.flush()
        if self.journal.failed is not None:
            raise self._fail()
        self.journal.commit()

    def append(self, block: np.ndarray) -> None:
        """Append rows (column 0 time, then each signal's elements in order) and flush."""
        if self.error is not None:
            raise self.error
        n = block.shape[0]
        if n == 0:
            return
        new = self.rows + n
        self.time.resize((new,))
        self.time[self.rows:new] = block[:, 0]
        col = 1
        for ds, w in zip(self.datasets, self.widths):
            if w == 1:
                ds.resize((new,))
                ds[self.rows:new] = block[:, col]
            else:
                ds.resize((new, w))
                ds[self.rows:new] = block[:, col:col + w]
            col += w
        if self.journal.failed is None:
            self.file.flush()
        if self.journal.failed is not None:
            raise self._fail()
        self.journal.commit()
        self.rows = new
        self.t_last = float(block[-1, 0])

    def _close_h5(self) -> None:
        if getattr(self, "file", None) is not None and self.file.id.valid:
            try:
                self.file.close()
            except Exception:   # noqa: BLE001 - the journal keeps HDF5 out of write errors; be safe anyway
                pass

    def abandon(self) -> None:
        """Close and remove what was written (the old log, if any, stays as it was)."""
        self._close_h5()
        self.staged.discard()

    def _readable(self) -> bool:
        try:
            with open_log(self.staged.write_path, shown=self.path) as log:
                log.time()
            return True
        except PathError:
            return False

    def _fail(self) -> PathError:
        """After a failed write: close, keep the file rolled back to its last flush if it holds
        samples and reads as a log (it then replaces the old one), else remove it (the old log
        stays); the error to raise."""
        why = outputs.cause(self.journal.failed)
        self._close_h5()
        if self.rows and self._readable():      # a log without a sample never replaces an old one
            self.staged.commit()
            upto = f" up to t = {self.t_last:.6g} s" if self.t_last is not None else ""
            kept = f"the log keeps the {self.rows} samples{upto} written before"
        else:
            self.staged.discard()
            kept = "no log was kept" + ("" if self.staged.in_place else " (the old file is unchanged)")
        self.error = PathError(quote(self.path), f"cannot write the log: {why}; {kept}")
        return self.error

    def close(self, complete: bool, t_end: float) -> None:
        """Mark the file complete or not and close it; it then replaces the old log, if any (an
        unfinished log without a sample does not: the old one stays). An append cut short (by an exception in the middle of it) is trimmed away, so every
        dataset ends at the last whole chunk. A write that fails here raises PathError unless an
        earlier one already did (the file then holds its last flushed chunk)."""
        if self.error is not None or getattr(self, "file", None) is None or not self.file.id.valid:
            return
        if self.time.shape[0] != self.rows:
            self.time.resize((self.rows,))
        for ds in self.datasets:
            if ds.shape[0] != self.rows:
                ds.resize((self.rows,) + ds.shape[1:])
        self.file.attrs["complete"] = bool(complete)
        self.file.attrs["t_end"] = float(t_end)
        self._close_h5()
        if self.journal.failed is not None:
            raise self._fail()
        if not complete and not self.rows and not self.staged.in_place:
            self.staged.discard()             # an unfinished log without a sample: the old one stays
            self.kept_old = True
            return
        self.staged.commit()


# -- reading ----------------------------------------------------------------------------------------------

def _h5_message(exc: BaseException) -> str:
    """The useful part of an h5py error ('truncated file: eof = 10, ...')."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if "(" in text and text.endswith(")"):
        text = text[text.index("(") + 1:-1]
    return quote(text)


#: The longest unit or label a reader takes from a dataset's attributes (a log written by blocksim
#: holds at most 200 characters; a longer one, from a damaged or foreign file, is cut).
MAX_ATTR_TEXT_CHARS = 200


def text_attr(value: Any) -> str:
    """A text attribute as one printable line ('' for none or for a value that is not text)."""
    if isinstance(value, bytes):
        value = value.decode("utf-8", errors="replace")
    if not isinstance(value, str):
        return ""
    value = "".join(c if c.isprintable() else " " for c in value).strip()
    return value[:MAX_ATTR_TEXT_CHARS] + "..." if len(value) > MAX_ATTR_TEXT_CHARS else value


def dotted_name(dataset: str) -> str:
    """A dataset path as a signal name is written: 'sub/pi/y' -> 'sub/pi.y'."""
    block, slash, port = dataset.rpartition("/")
    return f"{block}.{port}" if slash else dataset


@dataclasses.dataclass(frozen=True)
class SignalInfo:
    """A logged signal as the log describes it (:meth:`Log.info`)."""

    name: str     # the dataset path under /signals, 'sub/pi/y'
    signal: str   # the name as the diagram wrote it, 'sub/pi.y'
    label: str    # what it is ('DC-link voltage'); the written name when the diagram gave no label
    unit: str     # '' when none

    def axis_label(self) -> str:
        """The label of an axis that shows it: 'DC-link voltage [V]', 'ref.y'."""
        return f"{self.label} [{self.unit}]" if self.unit else self.label


class Log:
    """An open blocksim log, read only (:func:`open_log`): its root attributes, ``/time`` and the
    signals under ``/signals``. Use as a context manager."""

    def __init__(self, path: str, fh: h5py.File, shown: str):
        self.path = path
        self.shown = shown
        self.file = fh
        self.attrs: dict[str, Any] = dict(fh.attrs)

    def __enter__(self) -> "Log":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.file.id.valid:
            self.file.close()

    def damaged(self, what: str, exc: BaseException | None = None) -> PathError:
        detail = f": {_h5_message(exc)}" if exc is not None else ""
        return PathError(quote(self.shown), f"is a damaged log: {what}{detail}")

    def names(self) -> list[str]:
        """The logged signals' dataset names ('block/port', 'sub/block/port'), sorted."""
        group = self.file.get("signals")
        names: list[str] = []
        if isinstance(group, h5py.Group):
            try:
                group.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
            except Exception as exc:   # noqa: BLE001 - a damaged group
                raise self.damaged("cannot list /signals", exc) from None
        return sorted(names)

    def missing(self, name: str, what: str | None = None) -> MissingSignal:
        """The error for a signal the log lacks (naming the ones it has)."""
        have = ", ".join(self.names()) or "no signals"
        label = f" ({what})" if what else ""
        return MissingSignal(quote(self.shown), f"signal '{quote(name)}'{label} is not in {quote(self.shown)} "
                                            f"(it has: {quote(have) if len(have) > 2000 else have})")

    def dataset(self, name: str, what: str | None = None, shown: str | None = None) -> h5py.Dataset:
        """The dataset of signal ``name`` ('block/port'); PathError naming ``shown`` (the name as the
        user wrote it) when the log has none."""
        try:
            ds = self.file["signals"].get(name) if isinstance(self.file.get("signals"), h5py.Group) else None
        except Exception:   # noqa: BLE001 - a bad name ('a//b') or a damaged group
            ds = None
        if not isinstance(ds, h5py.Dataset):
            raise self.missing(shown or name, what)
        return ds

    def _read(self, ds: h5py.Dataset, label: str) -> np.ndarray:
        if ds.dtype.kind not in "fiub" or ds.ndim not in (1, 2):
            raise self.damaged(f"'{label}' is not a 1-D or 2-D numeric dataset")
        size = int(np.prod(ds.shape, dtype=np.float64)) * ds.dtype.itemsize
        if size > max_memory_log_bytes():
            raise PathError(quote(self.shown), f"'{label}' holds {size:.3g} bytes, more than the "
                                               f"{max_memory_log_bytes():.3g} bytes a log may take in memory")
        try:
            return ds[()]
        except Exception as exc:   # noqa: BLE001 - a truncated or corrupt chunk
            raise self.damaged(f"cannot read '{label}'", exc) from None

    def read(self, name: str, what: str | None = None, shown: str | None = None) -> np.ndarray:
        """The samples of signal ``name`` (1-D, or 2-D for a vector signal)."""
        return self._read(self.dataset(name, what, shown), f"signals/{name}")

    def time(self) -> np.ndarray:
        """``/time`` (float64)."""
        ds = self.file.get("time")
        if not isinstance(ds, h5py.Dataset) or ds.ndim != 1:
            raise self.damaged("it has no 1-D /time dataset")
        return np.asarray(self._read(ds, "time"), dtype=float)

    def info(self, name: str, shown: str | None = None) -> "SignalInfo":
        """What the log says about signal ``name`` ('block/port'): the name as the diagram wrote it,
        its label and unit (:class:`SignalInfo`); MissingSignal naming ``shown`` when it has none.
        A log written before the ``signal`` attribute existed kept the written name in ``label``."""
        ds = self.dataset(name, shown=shown)
        try:
            attrs = dict(ds.attrs)
        except Exception:   # noqa: BLE001 - attributes that cannot be read: the names are enough
            attrs = {}
        written = text_attr(attrs.get("signal"))
        label = text_attr(attrs.get("label"))
        if not written:                    # an older log: 'label' held the name as written
            written, label = label or dotted_name(name), ""
        return SignalInfo(name=name, signal=written, label=label or written, unit=text_attr(attrs.get("unit")))

    def signals(self) -> dict[str, np.ndarray]:
        """Every signal: {name: samples}."""
        return {name: self.read(name) for name in self.names()}


def open_log(path: str | os.PathLike, shown: str | None = None) -> Log:
    """Open a blocksim log for reading; PathError (``PATH: error: CAUSE``) when it is missing, a
    directory, not a regular file, empty, not HDF5, damaged or truncated, or an HDF5 file without
    a ``blocksim_version`` attribute (not a blocksim log). ``shown``: the name messages use."""
    path = os.fspath(path)
    shown = path if shown is None else shown
    where = quote(shown)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise PathError(where, "no such file") from None
    except OSError as exc:
        raise PathError(where, f"cannot read the file: {outputs.cause(exc)}") from None
    if stat.S_ISDIR(st.st_mode):
        raise PathError(where, "is a directory, not a log")
    if not stat.S_ISREG(st.st_mode):
        raise PathError(where, "is not a regular file, not a log")
    if st.st_size == 0:
        raise PathError(where, "is empty (0 bytes), not a log")
    if not os.access(path, os.R_OK):
        raise PathError(where, "cannot read the file: permission denied")
    if not outputs.is_hdf5(path):
        raise PathError(where, "is not an HDF5 file (no HDF5 signature), not a log")
    try:
        fh = h5py.File(path, "r", locking=False)
    except Exception as exc:   # noqa: BLE001 - h5py raises OSError, RuntimeError, ... for a damaged file
        raise PathError(where, f"is a damaged or truncated HDF5 file: {_h5_message(exc)}") from None
    try:
        log = Log(path, fh, shown)
    except Exception as exc:   # noqa: BLE001 - attributes that cannot be read
        fh.close()
        raise PathError(where, f"is a damaged log: cannot read its attributes: {_h5_message(exc)}") from None
    if "blocksim_version" not in log.attrs:
        log.close()
        raise PathError(where, "is an HDF5 file but not a blocksim log (it has no blocksim_version attribute)")
    return log


def read_log(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, Any]]:
    """Read a whole log: (time, {signal name: data}, root attributes); PathError as :func:`open_log`."""
    with open_log(path) as log:
        return log.time(), log.signals(), log.attrs
