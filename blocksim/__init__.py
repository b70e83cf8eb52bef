"""blocksim: YAML block diagrams compiled into one numba multi-rate schedule."""
from __future__ import annotations

from .api import Model, load_model, load_model_text
from .errors import DiagramError, SimulationError
from .version import __version__

__all__ = ["__version__", "DiagramError", "SimulationError", "load", "load_string"]


def load(path: str, overrides: dict | None = None, scenario: str | None = None, seed: int | None = None,
         allow_imports: list[str] | None = None) -> Model:
    """Parse, validate and flatten a diagram file; returns a :class:`blocksim.api.Model`.

    Args:
        path: the diagram's YAML file.
        overrides: parameter values on top of the diagram's: ``NAME`` for a diagram parameter,
            ``path.param`` for a block or subsystem parameter (``{"pi.kp": 4, "tau_s": "0.05"}``).
        scenario: a scenario file (or its name under ``scenarios/``) whose parameters, stop time
            and metric segments replace the diagram's (default: the diagram's own ``scenario`` key).
        seed: draws the scenario's ``random`` parameters (default: the scenario's or the
            diagram's seed).
        allow_imports: modules beyond the installed block libraries that the diagram's
            ``imports:`` and ``type: module:Class`` may name (their code runs; see
            docs/diagram-format.md).

    Returns:
        The loaded :class:`blocksim.api.Model`; ``.compile()`` makes it a
        :class:`blocksim.simulation.Simulation`.

    Raises:
        DiagramError: a mistake in the diagram or in the values given, at its ``FILE:LINE:COL``,
            or a diagram, subsystem or scenario file that cannot be read.
    """
    return load_model(path, overrides, scenario, seed, allow_imports=allow_imports)


def load_string(text: str, name: str = "<string>", base_dir: str = ".", overrides: dict | None = None,
                allow_imports: list[str] | None = None) -> Model:
    """Like :func:`load` for YAML text.

    Args:
        text: the diagram, as YAML.
        name: the file name its error messages give.
        base_dir: the folder its subsystem and scenario files resolve against.
        overrides: parameter values on top of the diagram's, as :func:`load` takes them.
        allow_imports: modules the diagram may import, as :func:`load` takes them.

    Returns:
        The loaded :class:`blocksim.api.Model`.
    """
    return load_model_text(text, name, base_dir, overrides, allow_imports=allow_imports)
