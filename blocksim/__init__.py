"""blocksim: YAML block diagrams compiled into one numba multi-rate schedule."""
from __future__ import annotations

__version__ = "0.1.0"

from .errors import DiagramError, SimulationError  # noqa: E402

__all__ = ["__version__", "DiagramError", "SimulationError", "load", "load_string"]


def load(path: str, overrides: dict | None = None, scenario: str | None = None, seed: int | None = None):
    """Parse, validate and flatten a diagram file; returns a :class:`blocksim.model.Model`.
    ``scenario``: a scenario file (or its name under ``scenarios/``) whose parameters, stop time
    and metric segments replace the diagram's (default: the diagram's own ``scenario`` key);
    ``seed`` draws its ``random`` parameters (default: the scenario's or the diagram's seed)."""
    from .model import load_model
    return load_model(path, overrides, scenario, seed)


def load_string(text: str, name: str = "<string>", base_dir: str = ".", overrides: dict | None = None):
    """Like :func:`load` for YAML text (subsystem files resolve against ``base_dir``)."""
    from .model import load_model_text
    return load_model_text(text, name, base_dir, overrides)
