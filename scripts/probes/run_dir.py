"""What the diagnostic scripts share: the arguments that name a training run and the simulator's
overrides, loading the run's trainer from its checkpoint, and temporary variants of a diagram.

Used by ``critic_gradient_check.py``, ``actor_step_check.py`` and ``td_target_slope.py``
(``diagram_variant``: ``power_split.py`` and ``rate_split.py``).
"""
from __future__ import annotations

import argparse
import contextlib
import os
from typing import Iterator

from cli import set_overrides

from .. import REPO


def add_run_args(ap: argparse.ArgumentParser, simulator: bool = True) -> None:
    """RUN_DIR, --diagram, --seed and --td3; with ``simulator`` also --set (parameter overrides
    of the simulator the script runs, e.g. dt_s=1e-6 or ba.pwm_interpolate=0)."""
    ap.add_argument("run_dir")
    ap.add_argument("--diagram", default=os.path.join(REPO, "diagrams", "dual_rectifier_drl.yaml"))
    ap.add_argument("--seed", type=int, default=0, help="the run's seed")
    ap.add_argument("--td3", action="append", default=[], metavar="KEY=VALUE",
                    help="the run's TD3Config overrides given to blocksim train (e.g. critic_form=advantage)")
    if simulator:
        ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="diagram parameter override for the simulator (e.g. dt_s=1e-6), repeatable")


def simulator_overrides(args: argparse.Namespace) -> dict[str, str]:
    """The --set pairs as a parameter-override dict (``blocksim``'s own parser: cli.set_overrides)."""
    return set_overrides(args.set)


def load_trainer(args: argparse.Namespace):
    """The run's Trainer with its checkpoint loaded (networks, replay, counters). The actor's size
    is the checkpoint's unless --td3 gives one: the runs made before the diagrams' linear actor
    (``actor_hidden: []``) have the 64-32 one."""
    # torch (the learn extra) is imported when a probe loads a run
    import torch

    from controllers.learning.train import Trainer, parse_config_overrides
    path = os.path.join(args.run_dir, "checkpoint.pt")
    overrides = parse_config_overrides(args.td3)
    saved = torch.load(path, weights_only=True)["td3"]["config"].get("actor_hidden")
    overrides.setdefault("actor_hidden", None if saved is None else tuple(saved))
    trainer = Trainer(args.diagram, os.path.join(args.run_dir, "check"), seed=args.seed, td3_overrides=overrides)
    trainer.load_checkpoint(path)
    return trainer


@contextlib.contextmanager
def diagram_variant(diagram: str, text: str | None, name: str) -> Iterator[str]:
    """The path of a temporary copy of ``diagram`` holding ``text``, written next to it as
    ``name`` (so that its relative paths hold) and removed afterwards; ``text`` None: the
    diagram itself."""
    if text is None:
        yield diagram
        return
    path = os.path.join(os.path.dirname(os.path.abspath(diagram)), name)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    try:
        yield path
    finally:
        os.remove(path)
