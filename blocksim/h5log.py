"""HDF5 logs: ``/time`` and ``/signals/<block path>/<port>``, chunked, compressed, resizable,
flushed after every chunk so that a file is readable after a crash or Ctrl-C."""
from __future__ import annotations

import hashlib
import json
import os
from typing import Any

import h5py
import numpy as np

from .version import __version__


class H5Log:
    """Append-only writer for one run's log."""

    def __init__(self, path: str, layout, seed: int, stop_time: float, decimation: int,
                 overrides: dict[str, Any] | None = None):
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        self.path = path
        self.file = h5py.File(path, "w")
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
        chunk_rows = 4096
        self.time = self.file.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8",
                                             chunks=(chunk_rows,), compression="gzip", compression_opts=4)
        self.time.attrs["unit"] = "s"
        self.time.attrs["decimation"] = int(decimation)
        group = self.file.require_group("signals")
        self.datasets = []
        for s, w in zip(layout.log_signals, self.widths):
            shape, maxshape, chunks = ((0,), (None,), (chunk_rows,)) if w == 1 else \
                ((0, w), (None, w), (max(1, chunk_rows // w), w))
            ds = group.create_dataset(s.name, shape=shape, maxshape=maxshape, dtype="f8", chunks=chunks,
                                      compression="gzip", compression_opts=4, shuffle=True)
            ds.attrs["unit"] = s.unit
            ds.attrs["decimation"] = int(decimation)
            ds.attrs["sample_time"] = s.rate
            ds.attrs["label"] = s.label
            self.datasets.append(ds)
        self.rows = 0
        self.file.flush()

    def append(self, block: np.ndarray) -> None:
        """Append rows (column 0 time, then each signal's elements in order) and flush."""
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
        self.rows = new
        self.file.flush()

    def close(self, complete: bool, t_end: float) -> None:
        """Mark the file complete or not and close it. An append cut short (by an exception in the
        middle of it) is trimmed away, so every dataset ends at the last whole chunk."""
        if self.file.id.valid:
            if self.time.shape[0] != self.rows:
                self.time.resize((self.rows,))
            for ds in self.datasets:
                if ds.shape[0] != self.rows:
                    ds.resize((self.rows,) + ds.shape[1:])
            self.file.attrs["complete"] = bool(complete)
            self.file.attrs["t_end"] = float(t_end)
            self.file.close()


def read_log(path: str) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, Any]]:
    """Read a whole log: (time, {signal name: data}, root attributes)."""
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as fh:
        time = fh["time"][()]
        if "signals" in fh:
            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    out[name] = obj[()]
            fh["signals"].visititems(visit)
        attrs = dict(fh.attrs)
    return time, out, attrs
