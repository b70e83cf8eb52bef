"""The repository's tools, run from the repository root as modules (``python -m scripts.NAME``).

``results_pi`` and ``results_drl`` write ``docs/results-pi.md`` and ``docs/results.md``;
``select_policy`` picks the policy file to ship from a training run. ``scripts.probes`` holds the
research probes behind the notes in ``docs/notes/``.
"""
from __future__ import annotations

import os

#: The repository's root folder: the scripts' default paths and the working folder of the
#: ``blocksim`` commands they run are relative to it.
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
