"""Training a DRL agent block in the loop (``blocksim train``): the compiled diagram collects
transitions at the agent rate, TD3 learns between chunks, the new actor goes back into the
schedule's parameter array.

One episode (:meth:`Trainer.episode`): :meth:`~Trainer.start_episode` (step 1), then per chunk
:meth:`~Trainer.collect` (steps 2 and 3) and :meth:`~Trainer.learn` (steps 4 and 5):

1. draw the scenario's random parameters from the episode's seed (``seed + episode``: the
   neutral section moves from episode to episode), write them into the compiled schedule and
   reset it; the agent block is in ``explore`` mode;
2. for each chunk of ``chunk_agent_steps`` agent steps: write the chunk's exploration noise
   (std decayed per agent step, drawn from the trainer's seeded generator) into the block's
   noise table, advance the compiled loop, read the recorded rows [o, a, r, valid];
3. turn the rows into transitions (o_k, a_k, r_{k+1}, o_{k+1}) — only where both hits were
   valid (pulses released) — normalise the observations with the policy's statistics and add
   them to the replay at the maximum priority;
4. per transition one TD3 update (critic each time, actor every second) on a batch sampled
   with priorities p^α/Σp^α and IS weights (β annealed linearly to 1 over ``per.beta_updates``
   updates, so that a run of N episodes is the first N episodes of a longer one), new priorities
   max(|δ1|, |δ2|) + ε, one agent step (noise decay, soft target update every 10th);
5. pack the actor into the block's parameter vector: the next chunk acts with it.

After each episode: the policy file, a checkpoint from which ``--resume`` continues the same run
bit for bit, and the training curves (CSV, HDF5, PNG). The 10 s end of an episode is a
truncation: its last transitions bootstrap (terminated = 0).

The diagram's ``training:`` section (documented in docs/training.md) names the agent block, the
scenario, the TD3 preset and overrides, the replay and the policy's normalisation and scaling.
"""
from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import h5py
import numpy as np
import torch
import yaml
from torch import nn
from tqdm import tqdm

import blocksim
from blocksim import outputs
from blocksim.errors import DiagramError, Location
from blocksim.scenarios import draw_scenario, find_scenario
from blocksim.yamlio import key_loc, load_yaml_file, value_loc

from controllers.runtime.agent import POLICY_ACTION_REPEAT, POLICY_OBS_CLIP, agent_views, clip_observation
from controllers.runtime.policy import POLICY_FILE, Policy, pack

from .replay import PrioritizedReplay, beta_schedule, tree_update_batch
from .td3 import TD3, TD3Config
from .torch_policy import from_torch

TRAINING_KEYS = ("agent", "scenario", "episodes", "preset", "config", "prioritized", "per", "chunk_agent_steps",
                 "reward_scale", "terminate", "terminal_reward", "reward_bound", "init_linear",
                 "obs_names", "obs_mean", "obs_std", "obs_norm", "obs_clip", "action_names", "action_scale",
                 "action_offset", "decision_period_s", "warmup_decisions")
PRESETS = ("study", "authors", "scratch")
OBS_NORMS = ("fixed", "warmup")

#: The scratch preset's TD3 values (``preset: scratch``, what ``blocksim train --from-scratch``
#: uses): Stable-Baselines3's TD3 as an independent probe outside this repository ran it (2026-12-20:
#: the one setting that kept improving from random weights), every field that differs from
#: the study's named (docs/training.md, "The scratch preset").
SCRATCH_TD3: dict[str, Any] = {
    "hidden": (128, 128), "actor_lr": 1e-3, "critic_lr": 1e-3, "grad_clip": None, "weight_decay": 0.0,
    "gamma": 0.98, "tau": 0.005, "target_update_every": 1, "target_update_on": "policy_update",
    "policy_delay": 2, "smooth_std": 0.2, "smooth_std_decay": 0.0, "smooth_std_min": 0.0, "smooth_clip": 0.5,
    "explore_std": 0.1, "explore_std_decay": 0.0, "explore_std_min": 0.0, "buffer_size": 1_000_000,
    "batch_size": 256, "learning_starts": 2000, "updates_per_step": 1, "actor_out_scale": 0.1,
}
#: The scratch preset's training-section values: a 5 ms decision (the action held for the agent
#: periods in it, the reward averaged), rewards x 0.01, the terminal value from the reward's
#: bound, statistics of the observation from the random warm-up, clipped at ±5, 2,000 decisions
#: of uniform random actions before learning, uniform replay.
SCRATCH_TRAINING: dict[str, Any] = {
    "decision_period_s": 5e-3, "reward_scale": 0.01, "terminal_reward": "auto", "obs_norm": "warmup",
    "obs_clip": 5.0, "warmup_decisions": 2000, "prioritized": False,
}


def td3_preset(name: str) -> TD3Config:
    """The TD3Config of a training preset: ``study``, ``authors`` (TD3Config's own) or ``scratch``
    (the study's with :data:`SCRATCH_TD3`)."""
    if name == "scratch":
        return TD3Config.study().with_overrides(SCRATCH_TD3)
    return TD3Config.preset(name)


def terminal_value(max_abs_reward: float, reward_scale: float, gamma: float) -> float:
    """``terminal_reward: auto``: −reward_scale · max|r| / (1 − γ), the discounted sum of the worst
    (scaled) reward for ever. Crashing at decision k earns r_k + T and nothing after; holding on
    earns r_k + γ V(s_(k+1)) with V >= −reward_scale · max|r| / (1 − γ); so any T at or below
    γ times that bound leaves nothing to gain by ending the episode, and this T (one more worst
    reward than needed) is that bound. γ is per stored transition (per decision). With n-step
    returns the terminal value is added, discounted, where the last reward is, so the same T
    holds."""
    if not gamma < 1.0:
        raise ValueError(f"terminal_reward: auto needs gamma < 1 (the bound -max|r|/(1 - gamma)), gamma is {gamma}")
    return -reward_scale * max_abs_reward / (1.0 - gamma)

PER_KEYS = ("alpha", "beta0", "eps", "beta_updates")
CHECKPOINT_NAME = "checkpoint.pt"
CURVE_FIELDS = ("episode", "seed", "reward", "terminated", "sim_time_s", "udc_abs_error_mean_v", "udc_abs_error_max_v", "transitions",
                "updates", "critic_loss", "q_mean", "explore_std", "wall_s", "sim_s", "learn_s", "steps_per_s")

# What the trainer writes in its output folder, each replacing only a file of its own kind
# (blocksim.outputs): a policy, a torch checkpoint, the curves as CSV, HDF5 and PNG.
CHECKPOINT_FILE = outputs.Kind("a torch checkpoint (a zip archive with a data.pkl)",
                               lambda p: outputs.is_zip_with(p, "data.pkl"))
CURVES_CSV = outputs.Kind("training curves written by blocksim train (CSV)",
                          outputs.starts_with(",".join(CURVE_FIELDS[:3]).encode()))
CURVES_H5 = outputs.Kind("training curves written by blocksim train (HDF5 with a 'td3' attribute)",
                         lambda p: outputs.hdf5_has(p, attrs=("td3",)))
OUTPUT_FILES = {"policy_init.npz": POLICY_FILE, "policy.npz": POLICY_FILE, CHECKPOINT_NAME: CHECKPOINT_FILE,
                "training.csv": CURVES_CSV, "training.h5": CURVES_H5, "training.png": outputs.FIGURES["png"]}


@dataclass
class TrainingSpec:
    """The ``training:`` section of a diagram, checked."""

    agent: str
    scenario: str | None
    episodes: int = 40
    preset: str = "study"
    config: dict[str, Any] = field(default_factory=dict)
    prioritized: bool = True
    per_alpha: float = 0.6
    per_beta0: float = 0.4
    per_eps: float = 1e-6
    per_beta_updates: int = 500_000
    chunk_agent_steps: int = 10
    reward_scale: float = 1.0
    terminate_index: int | None = None
    terminate_limit: float = math.inf
    terminal_reward: float | str = 0.0          # a number or "auto" (terminal_value)
    reward_bound: float | None = None           # max |r| of the reward signal; None: the Reward block's
    init_linear: list[list[float]] | None = None
    obs_names: list[str] | None = None
    obs_mean: list[float] | float = 0.0
    obs_std: list[float] | float = 1.0
    obs_norm: str = "fixed"                     # "fixed": obs_mean/obs_std; "warmup": estimated in the warm-up
    obs_clip: float = 0.0                       # bound of the normalised observation (0: none)
    action_names: list[str] | None = None
    action_scale: list[float] | float = 1.0
    action_offset: list[float] | float = 0.0
    decision_period_s: float | None = None      # None: the agent block's action_repeat
    warmup_decisions: int = 0                   # decisions of uniform random actions before learning
    given: list[str] = field(default_factory=list)   # the keys the section sets itself

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class EpisodeRun:
    """One training episode's progress and tally, shared by :meth:`Trainer.collect` and
    :meth:`Trainer.learn`."""

    episode: int
    seed: int
    agent_steps: int = 0
    terminated: bool = False
    reward_sum: float = 0.0
    err_abs_sum: float = 0.0          # sum of |obs[0]| (the voltage error) over the transitions
    err_abs_max: float = 0.0
    transitions: int = 0
    updates: int = 0
    losses: list[float] = field(default_factory=list)
    q_means: list[float] = field(default_factory=list)
    sim_s: float = 0.0                # wall seconds in the compiled loop
    learn_s: float = 0.0              # wall seconds storing transitions and learning
    last_row: np.ndarray | None = None        # the previous chunk's last recorded row
    history: np.ndarray | None = None         # the rows an n-step window can still need (n_step > 1)
    chunk_decisions: int = 0                  # decisions (recorded rows) in the last chunk
    n_step_start: int = 0                     # the next n-step window's first row in ``history``
    noise_state: np.ndarray | None = None     # the AR(1) exploration noise's state


def training_spec(diagram: str) -> TrainingSpec:
    """Parse the ``training:`` section of the diagram file ``diagram``; DiagramError with
    file:line:col on bad input. (Read from the YAML itself: the agent block's policy file, which
    a full load needs, may not exist yet before the first training.)"""
    data, _text = load_yaml_file(diagram)
    top = Location(diagram)
    sec = data.get("training") if isinstance(data, dict) else None
    if sec is None:
        raise DiagramError(f"diagram '{diagram}' has no 'training' section (it names the agent block, the "
                           "scenario and the hyperparameters; see docs/training.md)", top)
    if not isinstance(sec, dict):
        raise DiagramError("'training' must be a mapping", top)
    for key in sec:
        if key not in TRAINING_KEYS:
            raise DiagramError(f"unknown key '{key}' in 'training' (known: {', '.join(TRAINING_KEYS)})",
                               key_loc(sec, key, top))

    def val(key, kind, default):
        if key not in sec:
            return default
        v = sec[key]
        loc = value_loc(sec, key, top)
        if kind == "int" and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise DiagramError(f"training '{key}' must be a positive integer, got {v!r}", loc)
        if kind == "bool" and not isinstance(v, bool):
            raise DiagramError(f"training '{key}' must be true or false, got {v!r}", loc)
        if kind == "str" and not isinstance(v, str):
            raise DiagramError(f"training '{key}' must be a string, got {v!r}", loc)
        if kind == "numbers":
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool)) or (
                isinstance(v, list) and all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in v))
            if not ok:
                raise DiagramError(f"training '{key}' must be a number or a list of numbers, got {v!r}", loc)
            return [float(e) for e in v] if isinstance(v, list) else float(v)
        if kind == "names" and not (isinstance(v, list) and all(isinstance(e, str) for e in v)):
            raise DiagramError(f"training '{key}' must be a list of names, got {v!r}", loc)
        if kind == "mapping" and not isinstance(v, dict):
            raise DiagramError(f"training '{key}' must be a mapping, got {v!r}", loc)
        return v

    agent = val("agent", "str", None)
    if agent is None:
        raise DiagramError("'training' needs 'agent': the path of the controllers.DRLAgent block", top)
    blocks = data.get("blocks", {})
    if not isinstance(blocks, dict) or not isinstance(blocks.get(agent), dict) or \
            blocks[agent].get("type") != "controllers.DRLAgent":
        raise DiagramError(f"training 'agent': '{agent}' is not a controllers.DRLAgent block of this diagram",
                           value_loc(sec, "agent", top))
    scenario = val("scenario", "str", None)
    per = val("per", "mapping", {})
    for key in per:
        if key not in PER_KEYS:
            raise DiagramError(f"unknown key '{key}' in training 'per' (known: {', '.join(PER_KEYS)})",
                               key_loc(per, key, top))
    preset = val("preset", "str", "study")
    if preset not in PRESETS:
        raise DiagramError(f"training 'preset' must be one of {', '.join(PRESETS)}, got {preset!r}",
                           value_loc(sec, "preset", top))
    for key, other in (("obs_names", "obs_std"), ("action_names", "action_scale")):
        if not isinstance(sec.get(key), list) and not isinstance(sec.get(other), list):
            raise DiagramError(f"'training' needs '{key}' (or '{other}' as a list): it sets the policy's size", top)
    term = val("terminate", "mapping", {})
    for key in term:
        if key not in ("obs", "limit"):
            raise DiagramError(f"unknown key '{key}' in training 'terminate' (known: obs, limit)",
                               key_loc(term, key, top))
    if term and not (isinstance(term.get("obs"), int) and isinstance(term.get("limit"), (int, float))):
        raise DiagramError("training 'terminate' needs 'obs' (an observation index) and 'limit' (a number)",
                           value_loc(sec, "terminate", top))
    reward_scale = val("reward_scale", "numbers", 1.0)
    if sec.get("terminal_reward") == "auto":
        terminal_reward: float | str = "auto"
    else:
        if isinstance(sec.get("terminal_reward"), str):
            raise DiagramError(f"training 'terminal_reward' must be a number or 'auto', got {sec['terminal_reward']!r}",
                               value_loc(sec, "terminal_reward", top))
        terminal_reward = val("terminal_reward", "numbers", 0.0)
        if isinstance(terminal_reward, list):
            raise DiagramError(f"training 'terminal_reward' must be a number or 'auto', got {sec['terminal_reward']!r}",
                               value_loc(sec, "terminal_reward", top))
    if isinstance(reward_scale, list):
        raise DiagramError("training 'reward_scale' is a single number", value_loc(sec, "reward_scale", top))

    def single(key: str, default, low: float, low_ok: bool, what: str):
        v = val(key, "numbers", default)
        if v is None:
            return None
        if isinstance(v, list) or not math.isfinite(v) or v < low or (v == low and not low_ok):
            raise DiagramError(f"training '{key}' must be {what}, got {sec[key]!r}", value_loc(sec, key, top))
        return v

    reward_bound = single("reward_bound", None, 0.0, False, "a number > 0 (the largest |r| of the reward signal)")
    obs_clip = single("obs_clip", 0.0, 0.0, True, "a number >= 0 (0: no clipping)")
    decision_period_s = single("decision_period_s", None, 0.0, False, "a duration in seconds > 0")
    obs_norm = val("obs_norm", "str", "fixed")
    if obs_norm not in OBS_NORMS:
        raise DiagramError(f"training 'obs_norm' must be one of {', '.join(OBS_NORMS)}, got {obs_norm!r}",
                           value_loc(sec, "obs_norm", top))
    warmup = sec.get("warmup_decisions", 0)
    if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < 0:
        raise DiagramError(f"training 'warmup_decisions' must be an integer >= 0, got {warmup!r}",
                           value_loc(sec, "warmup_decisions", top))
    if obs_norm == "warmup" and "warmup_decisions" in sec and warmup == 0:
        raise DiagramError("training 'obs_norm: warmup' estimates the statistics over the warm-up: "
                           "'warmup_decisions' must be > 0", value_loc(sec, "warmup_decisions", top))
    init_linear = sec.get("init_linear")
    if init_linear is not None and not (isinstance(init_linear, list) and init_linear and all(
            isinstance(r, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in r)
            for r in init_linear)):
        raise DiagramError("training 'init_linear' must be a matrix (one row of gains per action)",
                           value_loc(sec, "init_linear", top))
    return TrainingSpec(
        agent=agent, reward_scale=reward_scale, terminal_reward=terminal_reward, reward_bound=reward_bound,
        obs_clip=obs_clip, decision_period_s=decision_period_s, obs_norm=obs_norm, warmup_decisions=warmup,
        given=sorted(str(k) for k in sec),
        init_linear=None if init_linear is None else [[float(v) for v in r] for r in init_linear],
        terminate_index=term.get("obs") if term else None,
        terminate_limit=float(term["limit"]) if term else math.inf,
        scenario=None if scenario is None else os.path.join(os.path.dirname(os.path.abspath(diagram)), scenario),
        episodes=val("episodes", "int", 40), preset=preset, config=dict(val("config", "mapping", {})),
        prioritized=val("prioritized", "bool", True),
        per_alpha=float(per.get("alpha", 0.6)), per_beta0=float(per.get("beta0", 0.4)),
        per_eps=float(per.get("eps", 1e-6)), per_beta_updates=int(per.get("beta_updates", 500_000)), chunk_agent_steps=val("chunk_agent_steps", "int", 10),
        obs_names=val("obs_names", "names", None), obs_mean=val("obs_mean", "numbers", 0.0),
        obs_std=val("obs_std", "numbers", 1.0), action_names=val("action_names", "names", None),
        action_scale=val("action_scale", "numbers", 1.0), action_offset=val("action_offset", "numbers", 0.0))


def _config_value(text: str) -> Any:
    """A ``--set key=value`` value: YAML scalar or list (``[64, 32]``, ``1e-3``, ``true``)."""
    value = yaml.safe_load(text)
    if isinstance(value, str):        # YAML 1.1 reads 5e-4 (no dot) as a string
        try:
            value = float(value)
        except ValueError:
            pass
    return tuple(value) if isinstance(value, list) else value


def parse_config_overrides(pairs: list[str]) -> dict[str, Any]:
    """``["actor_lr=1e-3", "hidden=[64,32]"]`` → dict; ValueError for a malformed pair."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--td3 expects KEY=VALUE, got {pair!r}")
        out[key.strip()] = _config_value(text)
    return out


class Trainer:
    """TD3 on a diagram's agent block; see the module docstring for one episode's steps."""

    def __init__(self, diagram: str, out_dir: str, *, seed: int | None = None, episodes: int | None = None,
                 scenario: str | None = None, td3_overrides: dict[str, Any] | None = None,
                 overrides: dict[str, Any] | None = None, prioritized: bool | None = None,
                 reward_kind: str | None = None, from_scratch: bool = False,
                 init_linear: Sequence[Sequence[float]] | None = None, preset: str | None = None) -> None:
        """``init_linear`` replaces the training section's warm-start gains (physical units, one
        row per action); it cannot be combined with ``from_scratch``. ``preset`` replaces the
        section's; ``from_scratch`` without one uses ``scratch``, whose training settings
        (:data:`SCRATCH_TRAINING`) then replace the section's (they serve the warm start), as its
        TD3 values replace the section's ``config``."""
        # one thread: the networks are small (64-32), so more threads add overhead, and a fixed
        # thread count keeps a run bit-reproducible
        torch.set_num_threads(1)
        # flush subnormal floats to zero: with small rewards and the warm start's 1 % residual
        # weights, Adam's moments and the gradients of the quiet units reach the subnormal range,
        # where CPU arithmetic is ~15x slower (28 ms against 1.7 ms per update, measured)
        torch.set_flush_denormal(True)

        self.diagram = os.path.abspath(diagram)
        self.out_dir = os.path.abspath(out_dir)
        outputs.check_folder(out_dir, create=False)
        self.inputs: list[tuple[str, str]] = [(self.diagram, "the diagram")]
        for name, kind in OUTPUT_FILES.items():          # every output checked before the first is written
            outputs.check_target(os.path.join(out_dir, name), kind, self.inputs)
        outputs.check_folder(out_dir)
        self.overrides = dict(overrides or {})
        if reward_kind is not None:
            if reward_kind not in ("shaped", "unified"):
                raise ValueError(f"reward must be 'shaped' or 'unified', got {reward_kind!r}")
            self.overrides["shaped_reward"] = 1 if reward_kind == "shaped" else 0
        self.spec = spec = training_spec(self.diagram)
        if scenario is not None:
            spec.scenario = find_scenario(scenario, os.path.dirname(self.diagram))
        if episodes is not None:
            spec.episodes = int(episodes)
        if preset is None and from_scratch:
            preset = "scratch"
        if preset is not None:
            if preset not in PRESETS:
                raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
            spec.preset = preset
        self.preset_keys: set[str] = set()       # the training settings the preset set
        if spec.preset == "scratch":
            # the preset's training settings: from scratch they replace the section's (which
            # serve the warm start); a section that names the preset itself keeps its own keys
            for key, value in SCRATCH_TRAINING.items():
                if from_scratch or key not in spec.given:
                    setattr(spec, key, value)
                    self.preset_keys.add(key)
        if prioritized is not None:
            spec.prioritized = bool(prioritized)
        if from_scratch:
            # the Glorot start and the preset as it is (the section's config overrides serve the
            # warm start). With the study preset (the study's method) `hidden`, the study's
            # network sizes, is kept: a linear actor, `actor_hidden: []`, belongs to the warm start
            spec.init_linear = None
            spec.config = {k: v for k, v in spec.config.items() if k == "hidden" and spec.preset != "scratch"}
        if init_linear is not None:
            if from_scratch:
                raise ValueError("init_linear and from_scratch exclude each other: from scratch ignores the warm start")
            spec.init_linear = [[float(v) for v in row] for row in init_linear]
        cfg_over = dict(spec.config)          # TD3Config makes hidden and actor_hidden tuples
        cfg_over.update(td3_overrides or {})
        cfg = td3_preset(spec.preset).with_overrides(cfg_over)
        if seed is not None:
            cfg = cfg.with_overrides({"seed": int(seed)})
        self.cfg = cfg
        self.seed = cfg.seed

        self.obs_dim = len(spec.obs_names) if spec.obs_names else len(spec.obs_std)
        self.act_dim = len(spec.action_names) if spec.action_names else len(spec.action_scale)
        self.td3 = TD3(self.obs_dim, self.act_dim, cfg)
        self.obs_mean = _vec(spec.obs_mean, self.obs_dim, "obs_mean")
        self.obs_std = np.maximum(_vec(spec.obs_std, self.obs_dim, "obs_std"), 1e-12)
        self.obs_clip = float(spec.obs_clip)
        # obs_norm: warmup: the replay holds raw observations until the warm-up's statistics
        # are frozen (no update happens before), then they are normalised in place
        self.obs_stats = ObsStats(self.obs_dim)
        self.stats_frozen = spec.obs_norm == "fixed"
        if not self.stats_frozen and spec.warmup_decisions < 1:
            raise ValueError("training 'obs_norm: warmup' needs 'warmup_decisions' > 0 (the statistics are "
                             "estimated over the warm-up)")
        self.action_repeat: int | None = None       # known once the diagram is compiled
        # the warm-up counts the decisions made with the pulses released (a held start-up is
        # no decision of the agent's), and lasts to the end of the chunk that completes it
        self.warmup_valid = 0
        self.warmup_over = spec.warmup_decisions == 0
        self.action_scale = _vec(spec.action_scale, self.act_dim, "action_scale")
        self.action_offset = _vec(spec.action_offset, self.act_dim, "action_offset")

        if spec.init_linear is not None:
            gains = np.array(spec.init_linear, dtype=float)
            if gains.shape != (self.act_dim, self.obs_dim):
                raise ValueError(f"training 'init_linear' is {gains.shape[0]} x {gains.shape[1]}, the policy needs "
                                 f"{self.act_dim} x {self.obs_dim} (one row per action, one column per observation)")
            embed_linear(self.td3.actor, gains * self.obs_std[None, :] / self.action_scale[:, None])
            self.td3.actor_target.load_state_dict(self.td3.actor.state_dict())
        self.episode_index = 0
        init_path = os.path.join(self.out_dir, "policy_init.npz")
        self._save_policy(init_path)
        self.agent_overrides = {f"{spec.agent}.policy": init_path, f"{spec.agent}.mode": "explore"}
        self.model = blocksim.load(self.diagram, {**self.overrides, **self.agent_overrides},
                                   scenario=spec.scenario, seed=self.seed)
        self.sim = self.model.compile()
        node = self.sim._by_path[spec.agent]
        block = self.model.blocks[spec.agent]
        views = agent_views(self.sim, spec.agent)
        self._p_noise, self._p_policy = views["noise"], views["policy"]
        self._z_count, self._z_record = views["count"], views["record"]
        rows = node.block.n_rec
        self.agent_period_s = float(node.block.pack()[0])
        if rows < spec.chunk_agent_steps:
            raise DiagramError(f"block '{spec.agent}': record_steps = {rows} is smaller than training "
                               f"chunk_agent_steps = {spec.chunk_agent_steps}", block.loc)
        steps_per_hit = self.agent_period_s / self.sim.dt
        if abs(steps_per_hit - round(steps_per_hit)) > 1e-6:
            raise DiagramError(f"block '{spec.agent}': its period {self.agent_period_s} s is not a multiple of the "
                               f"base step {self.sim.dt} s", block.loc)
        self.steps_per_hit = int(round(steps_per_hit))
        self.stop_time = float(self.model.solver["stop_time"])
        self.agent_steps_per_episode = int(round(self.stop_time / self.agent_period_s))
        self._p_repeat, self._p_random_rows = views["repeat"], views["random_rows"]
        self.action_repeat = self._decision_repeat(spec, node.block, block.loc)
        self._p_repeat[0] = float(self.action_repeat)
        self._save_policy(init_path)            # now with the decision step the block runs
        self.terminal_reward = self._terminal_reward(spec, cfg, node)

        alpha = spec.per_alpha if spec.prioritized else 0.0     # alpha = 0: uniform sampling, IS weights 1
        self.replay = PrioritizedReplay(cfg.buffer_size, self.obs_dim, self.act_dim, alpha=alpha, eps=spec.per_eps)
        self.rng = np.random.default_rng(np.random.SeedSequence([self.seed, 1]))   # noise and batch sampling
        self.episode_index = 0
        self.curves: list[dict[str, Any]] = []
        self._p_policy[:] = pack(self.policy())
        self._head = 1 + 2 * self.obs_dim + 2 * self.act_dim      # the weights start after this (pack's layout)

    def _decision_repeat(self, spec: TrainingSpec, block, loc: Location) -> int:
        """Agent periods per decision: ``decision_period_s`` over the agent's period, or the
        block's own (its ``action_repeat``, 1 by default)."""
        if spec.decision_period_s is None:
            return int(block.action_repeat)
        ratio = spec.decision_period_s / self.agent_period_s
        repeat = int(round(ratio))
        if "decision_period_s" in self.preset_keys:
            # the preset's 5 ms is nominal: the nearest whole number of agent periods, at least one
            repeat = max(repeat, 1)
        elif repeat < 1 or abs(ratio - repeat) > 1e-6:
            raise DiagramError(f"training 'decision_period_s' = {spec.decision_period_s} s is not a multiple of the "
                               f"agent's period {self.agent_period_s} s", Location(self.diagram))
        given = int(block.values["action_repeat"])
        if given and given != repeat:
            raise DiagramError(f"block '{spec.agent}': action_repeat = {given} but training 'decision_period_s' = "
                               f"{spec.decision_period_s} s is {repeat} agent periods", loc)
        return repeat

    def _terminal_reward(self, spec: TrainingSpec, cfg: TD3Config, node) -> float:
        """The (scaled) terminal reward: the section's number, or for ``auto``
        :func:`terminal_value` from the reward's bound (``reward_bound``, or the bound of the
        ``controllers.Reward`` block that drives the agent's reward input)."""
        if spec.terminal_reward != "auto":
            return float(spec.terminal_reward)
        bound = spec.reward_bound
        if bound is None:
            driver = node.drivers.get("reward")
            src = self.sim._by_path[driver[0]].block if driver else None
            if src is None or not hasattr(src, "max_abs_reward"):
                raise DiagramError("training 'terminal_reward: auto' needs the reward's bound: the agent's reward "
                                   "input is not driven by a controllers.Reward block; give 'reward_bound'",
                                   Location(self.diagram))
            bound = src.max_abs_reward(int(src.in_widths.get("e_i", 0)))
        return terminal_value(bound, spec.reward_scale, cfg.gamma)

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations as the replay holds them: clipped and normalised as the deployed agent
        does (:func:`controllers.runtime.agent.clip_observation`), raw while the warm-up's
        statistics are not yet frozen."""
        if not self.stats_frozen:
            return obs
        return (clip_observation(obs, self.obs_mean, self.obs_std, self.obs_clip) - self.obs_mean) / self.obs_std

    def freeze_obs_stats(self) -> None:
        """End of the warm-up (``obs_norm: warmup``): the statistics of the observations recorded
        in it become the policy's normalisation (a component that did not vary keeps the
        section's std), the replay's raw observations are normalised in place, and the block
        normalises with them from the next chunk on."""
        mean, std = self.obs_stats.mean_std()
        self.obs_mean = mean
        self.obs_std = np.where(std > 1e-12, std, self.obs_std)
        self.stats_frozen = True
        n = self.replay.size
        for view in (self.replay.obs, self.replay.next_obs):
            view[:n] = self.normalise(view[:n].astype(np.float64))
        d = self.obs_dim
        self._p_policy[1:1 + d] = self.obs_mean
        self._p_policy[1 + d:1 + 2 * d] = self.obs_std

    # -- policy ------------------------------------------------------------------------------
    def policy(self) -> Policy:
        """The current actor as a policy file object (normalisation, scaling, configuration)."""
        return from_torch(self.td3.actor, obs_mean=self.obs_mean, obs_std=self.obs_std,
                          action_scale=self.action_scale, action_offset=self.action_offset,
                          obs_names=self.spec.obs_names, action_names=self.spec.action_names,
                          config={"algorithm": "TD3", "td3": _jsonable(self.cfg.to_dict()),
                                  "training": _jsonable(self.spec.to_dict()), "seed": self.seed,
                                  "diagram": os.path.basename(self.diagram),
                                  "episodes_trained": self.episode_index,
                                  "agent_steps": self.td3.agent_steps,
                                  **({} if self.action_repeat is None else {POLICY_ACTION_REPEAT: self.action_repeat}),
                                  POLICY_OBS_CLIP: self.obs_clip})

    def _write_policy(self) -> None:
        """The actor's weights into the block's parameter vector (the normalisation and scaling in
        front of them, as :func:`controllers.runtime.policy.pack` lays them out, are written once)."""
        with torch.no_grad():
            flat = torch.cat([p.detach().reshape(-1) for p in self.td3.actor.parameters()])
        self._p_policy[self._head:] = flat.double().numpy()

    # -- one episode -------------------------------------------------------------------------
    def episode_seed(self, episode: int) -> int:
        return self.seed + episode

    def episode(self, on_chunk: Callable[[int, int], None] | None = None) -> dict[str, Any]:
        """Run one training episode (see the module docstring): per chunk of agent steps
        :meth:`collect` then :meth:`learn`. ``on_chunk(agent_steps, transitions_so_far)`` after
        each chunk (a progress bar). Returns the episode's curve row."""
        run = self.start_episode()
        t0 = time.perf_counter()
        while run.agent_steps < self.agent_steps_per_episode:
            n = min(self.spec.chunk_agent_steps, self.agent_steps_per_episode - run.agent_steps)
            valid, terminated = self.collect(run, n)
            tl = time.perf_counter()
            self.learn(run, valid, run.chunk_decisions)
            run.learn_s += time.perf_counter() - tl
            if on_chunk is not None:
                on_chunk(n, run.transitions)
            if terminated:
                if on_chunk is not None:
                    on_chunk(self.agent_steps_per_episode - run.agent_steps, run.transitions)
                break
        wall = time.perf_counter() - t0
        self.episode_index += 1
        row = {"episode": run.episode, "seed": run.seed, "reward": run.reward_sum, "terminated": run.terminated,
               "sim_time_s": run.agent_steps * self.agent_period_s,
               "udc_abs_error_mean_v": run.err_abs_sum / max(run.transitions, 1),
               "udc_abs_error_max_v": run.err_abs_max,
               "transitions": run.transitions, "updates": run.updates,
               "critic_loss": float(np.mean(run.losses)) if run.losses else math.nan,
               "q_mean": float(np.mean(run.q_means)) if run.q_means else math.nan,
               "explore_std": self.td3.explore_std,
               "wall_s": wall, "sim_s": run.sim_s, "learn_s": run.learn_s,
               "steps_per_s": run.agent_steps / wall}
        self.curves.append(row)
        return row

    def start_episode(self) -> EpisodeRun:
        """Draw the episode's scenario parameters from its seed, write them into the compiled
        schedule, reset it and empty the agent's record table; returns the episode's tally."""
        run = EpisodeRun(episode=self.episode_index, seed=self.episode_seed(self.episode_index))
        if self.model.scenario:
            drawn = draw_scenario(self.model.scenario["file"], run.seed)
            if drawn:
                self.sim.set_params(drawn)
        self.sim.reset(run.seed)
        self._z_count[0] = 0.0
        return run

    def collect(self, run: EpisodeRun, n: int) -> tuple[int, bool]:
        """One chunk of ``n`` agent steps in the compiled loop (SB3's ``collect_rollouts``): write
        the chunk's exploration noise into the agent's noise table, advance the schedule, read the
        rows it recorded, cut them at a termination, and store the transitions between valid hits
        in the replay (normalised, at the maximum priority). Returns (the number of valid 1-step
        transitions, which sets the number of updates; whether the episode terminated)."""
        spec, td3, cfg = self.spec, self.td3, self.cfg
        d, m = self.obs_dim, self.act_dim
        # exploration noise of this chunk: std decayed once per agent step
        std = td3.explore_std
        stds = np.empty(n)
        for j in range(n):
            stds[j] = std
            std = max(std * (1.0 - cfg.explore_std_decay), cfg.explore_std_min)
        xi = self.rng.standard_normal((n, self.act_dim))
        if cfg.explore_correlation > 0.0:
            xi, run.noise_state = ar1_noise(xi, cfg.explore_correlation, run.noise_state)
        self._p_noise[:n] = stds[:, None] * xi
        # the warm-up: its decisions' noise rows are uniform random actions (the block takes them
        # as the action, not as noise on the policy's)
        random_rows = 0 if self.warmup_over else n
        if random_rows:
            self._p_noise[:random_rows] = self.rng.uniform(-1.0, 1.0, (random_rows, self.act_dim))
        self._p_random_rows[0] = float(random_rows)
        ts = time.perf_counter()
        self.sim.advance(n * self.steps_per_hit)
        run.sim_s += time.perf_counter() - ts
        count = int(self._z_count[0])
        rows = self._z_record[:count].copy()
        self._z_count[0] = 0.0
        run.agent_steps += n
        # TD3's agent steps are decisions (one recorded row each; one per hit at action_repeat 1)
        run.chunk_decisions = n if self.action_repeat == 1 else count
        terminated_at = None
        if spec.terminate_index is not None:
            bad = np.nonzero((rows[:, d + m + 1] > 0.5)
                             & (np.abs(rows[:, spec.terminate_index]) > spec.terminate_limit))[0]
            if bad.size:
                terminated_at = int(bad[0])
                rows = rows[:terminated_at + 1]
        run.terminated = terminated_at is not None
        if random_rows:
            warm = rows[rows[:, d + m + 1] > 0.5, :d]
            self.warmup_valid += warm.shape[0]
            if not self.stats_frozen:
                self.obs_stats.add(warm)
        seq = rows if run.last_row is None else np.vstack([run.last_row[None, :], rows])
        run.last_row = rows[-1].copy() if count else run.last_row
        ok = (seq[:-1, d + m + 1] > 0.5) & (seq[1:, d + m + 1] > 0.5)
        ts = time.perf_counter()
        if ok.any():
            rew = seq[1:][ok, d + m] * spec.reward_scale
            if run.terminated:
                rew[-1] += self.terminal_reward
            if cfg.n_step == 1:
                obs = self.normalise(seq[:-1][ok, :d])
                nxt = self.normalise(seq[1:][ok, :d])
                term = np.zeros(obs.shape[0])
                if run.terminated:
                    term[-1] = 1.0
                self.replay.add_batch(obs, seq[:-1][ok, d:d + m], rew, nxt, term)
            run.reward_sum += float(rew.sum())
            e = np.abs(seq[1:][ok, 0])
            run.err_abs_sum += float(e.sum())
            run.err_abs_max = max(run.err_abs_max, float(e.max()))
            run.transitions += int(ok.sum())
        if cfg.n_step > 1 and count:
            run.history = rows if run.history is None else np.vstack([run.history, rows])
            (o_n, a_n, r_n, o2_n, t_n), run.n_step_start = n_step_transitions(
                run.history, run.n_step_start, cfg.n_step, cfg.gamma, d, m, spec.reward_scale, run.terminated,
                self.terminal_reward)
            if o_n.shape[0]:
                self.replay.add_batch(self.normalise(o_n), a_n, r_n, self.normalise(o2_n), t_n)
            # keep only the rows a later window can still need
            run.history, run.n_step_start = run.history[run.n_step_start:], 0
        run.learn_s += time.perf_counter() - ts
        return int(ok.sum()), run.terminated

    def learn(self, run: EpisodeRun, transitions: int, agent_steps: int) -> None:
        """The gradient steps after a chunk (SB3's ``train``): ``updates_per_step`` TD3 updates per
        new transition (none until the replay holds ``learning_starts`` and a batch), each on a
        prioritized batch with new priorities from its TD errors; then ``agent_steps`` agent steps
        (decisions: noise decay, target updates) and the new actor into the schedule. No update
        during the warm-up (``warmup_decisions``); at its end the observation statistics are
        frozen (``obs_norm: warmup``)."""
        spec, td3, cfg = self.spec, self.td3, self.cfg
        for _ in range(transitions * cfg.updates_per_step):
            if len(self.replay) < max(cfg.learning_starts, cfg.batch_size) or not self.warmup_over:
                break
            beta = beta_schedule(td3.critic_updates, spec.per_beta0, spec.per_beta_updates)
            idx, w, batch = self.replay.sample(cfg.batch_size, beta, self.rng)
            info = td3.update(batch, w if spec.prioritized else None)
            if spec.prioritized:
                self.replay.update_priorities(idx, info["td_abs"])
            run.losses.append(info["critic_loss"])
            run.q_means.append(info["q_mean"])
            run.updates += 1
        for _ in range(agent_steps):
            td3.step()
        if not self.warmup_over and self.warmup_valid >= spec.warmup_decisions:
            self.warmup_over = True
            if not self.stats_frozen:
                self.freeze_obs_stats()
        self._write_policy()

    # -- output ------------------------------------------------------------------------------
    def _save_policy(self, path: str, pol: Policy | None = None) -> None:
        """Save a policy file where only a policy file (none of the run's inputs) may be replaced."""
        (pol or self.policy()).save(path, getattr(self, "inputs", ()))

    def save_episode_outputs(self) -> None:
        """Policy files, checkpoint and curves after an episode."""
        pol = self.policy()
        self._save_policy(os.path.join(self.out_dir, "policy.npz"), pol)
        self._save_policy(os.path.join(self.out_dir, f"policy_ep{self.episode_index:04d}.npz"), pol)
        self.save_checkpoint(os.path.join(self.out_dir, CHECKPOINT_NAME))
        write_curves(self.curves, self.out_dir, {"seed": self.seed, "diagram": self.diagram,
                                                 "td3": json.dumps(_jsonable(self.cfg.to_dict())),
                                                 "training": json.dumps(_jsonable(self.spec.to_dict()))})

    def save_checkpoint(self, path: str) -> None:
        """Everything needed to continue exactly: TD3 state, replay contents and priorities,
        the trainer's generator, the curves. Written with torch.save; read with weights_only=True."""
        r = self.replay
        n = r.size
        state = {
            "format": "blocksim.td3-checkpoint", "version": 1,
            "td3": self.td3.state_dict(),
            "replay": {"storage": torch.from_numpy(r.storage[:n].copy()),
                       "leaves": torch.from_numpy(r.leaves()[:n].copy()), "ptr": r.ptr, "size": n,
                       "capacity": r.capacity, "alpha": r.alpha, "eps": r.eps},
            "rng": _rng_state(self.rng), "episode_index": self.episode_index,
            "curves": json.dumps(self.curves), "seed": self.seed,
            "spec": json.dumps(_jsonable(self.spec.to_dict())),
            "obs_norm": {"mean": torch.from_numpy(self.obs_mean.copy()), "std": torch.from_numpy(self.obs_std.copy()),
                         "frozen": self.stats_frozen, "stats": self.obs_stats.state()},
            "warmup": {"valid": self.warmup_valid, "over": self.warmup_over},
        }
        outputs.write_file(path, CHECKPOINT_FILE, lambda tmp: torch.save(state, tmp), getattr(self, "inputs", ()))

    def load_checkpoint(self, path: str) -> None:
        """Continue from :meth:`save_checkpoint` output (same diagram, seed and configuration)."""
        try:
            state = torch.load(path, weights_only=True)
        except Exception as exc:     # a corrupt or foreign file: say which
            raise ValueError(f"cannot read checkpoint {path!r}: {exc}") from None
        if not isinstance(state, dict) or state.get("format") != "blocksim.td3-checkpoint":
            raise ValueError(f"{path!r} is not a blocksim TD3 checkpoint")
        if int(state["seed"]) != self.seed:
            raise ValueError(f"checkpoint {path!r} was made with seed {state['seed']}, this run has seed {self.seed}")
        self.td3.load_state_dict(state["td3"])
        rep = state["replay"]
        r = self.replay
        if int(rep["capacity"]) != r.capacity:
            raise ValueError(f"checkpoint replay capacity {rep['capacity']} != {r.capacity}")
        n = int(rep["size"])
        r.storage[:n] = rep["storage"].numpy()
        leaves = rep["leaves"].numpy().astype(np.float64)
        tree_update_batch(r.sum_tree, r.max_tree, np.arange(n, dtype=np.int64), leaves)
        r.ptr, r.size = int(rep["ptr"]), n
        _set_rng_state(self.rng, state["rng"])
        self.episode_index = int(state["episode_index"])
        self.curves = json.loads(state["curves"])
        if "obs_norm" in state:
            norm = state["obs_norm"]
            self.obs_mean, self.obs_std = norm["mean"].numpy().copy(), norm["std"].numpy().copy()
            self.stats_frozen = bool(norm["frozen"])
            self.obs_stats.load_state(norm["stats"])
            self.warmup_valid, self.warmup_over = int(state["warmup"]["valid"]), bool(state["warmup"]["over"])
            d = self.obs_dim
            self._p_policy[1:1 + d] = self.obs_mean
            self._p_policy[1 + d:1 + 2 * d] = self.obs_std
        self._write_policy()

    # -- the whole run ---------------------------------------------------------------------
    def train(self, progress: bool = True, log: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
        """Episodes up to ``spec.episodes`` (continuing after a resumed checkpoint)."""
        total = self.spec.episodes * self.agent_steps_per_episode
        bar = tqdm(total=total, initial=self.episode_index * self.agent_steps_per_episode, unit="step",
                   disable=not progress, dynamic_ncols=True, smoothing=0.05)
        try:
            while self.episode_index < self.spec.episodes:
                bar.set_description(f"episode {self.episode_index + 1}/{self.spec.episodes}")
                row = self.episode(on_chunk=lambda n, _tr: bar.update(n))
                self.save_episode_outputs()
                bar.set_postfix(reward=f"{row['reward']:.1f}", udc_err=f"{row['udc_abs_error_mean_v']:.1f}V",
                                steps_s=f"{row['steps_per_s']:.0f}")
                if log is not None:
                    log(f"episode {row['episode'] + 1}: reward {row['reward']:.2f}, mean |e_udc| "
                        f"{row['udc_abs_error_mean_v']:.2f} V (max {row['udc_abs_error_max_v']:.0f} V), "
                        f"{row['wall_s']:.1f} s ({row['steps_per_s']:.0f} steps/s)")
        finally:
            bar.close()
        return self.curves


class ObsStats:
    """Mean and (population) standard deviation of observations added in batches, merged with
    Chan et al.'s pairwise update (numerically as good as numpy's two-pass over all of them)."""

    def __init__(self, dim: int) -> None:
        self.count = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)            # the sum of squared deviations from the mean

    def add(self, batch: np.ndarray) -> None:
        """Add the rows of ``batch`` (rows × dim)."""
        k = batch.shape[0]
        if k == 0:
            return
        b_mean = batch.mean(axis=0)
        b_m2 = ((batch - b_mean) ** 2).sum(axis=0)
        total = self.count + k
        delta = b_mean - self.mean
        self.mean = self.mean + delta * (k / total)
        self.m2 = self.m2 + b_m2 + delta * delta * (self.count * k / total)
        self.count = total

    def mean_std(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) of everything added; ValueError when nothing was."""
        if self.count == 0:
            raise ValueError("obs_norm: warmup recorded no valid observation in the warm-up (every decision held?)")
        return self.mean.copy(), np.sqrt(self.m2 / self.count)

    def state(self) -> dict[str, Any]:
        return {"count": self.count, "mean": torch.from_numpy(self.mean.copy()), "m2": torch.from_numpy(self.m2.copy())}

    def load_state(self, state: dict[str, Any]) -> None:
        self.count = int(state["count"])
        self.mean, self.m2 = state["mean"].numpy().copy(), state["m2"].numpy().copy()


def ar1_noise(xi: np.ndarray, rho: float, state: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Unit-variance AR(1) noise from white noise ``xi`` (steps × actions):
    n_k = rho n_(k-1) + sqrt(1 - rho^2) xi_k, started at n_0 = xi_0 when ``state`` is None (so
    every n_k has unit variance) and from ``state`` (the last n of the previous call) otherwise.
    Returns (n, the new state)."""
    out = np.empty_like(xi)
    gain = math.sqrt(1.0 - rho * rho)
    for j in range(xi.shape[0]):
        state = xi[j].copy() if state is None else rho * state + gain * xi[j]
        out[j] = state
    return out, state.copy()


def n_step_transitions(rows: np.ndarray, start: int, n: int, gamma: float, d: int, m: int, reward_scale: float,
                       terminated: bool, terminal_reward: float) -> tuple[tuple[np.ndarray, ...], int]:
    """The n-step transitions of an episode's recorded rows [o(i), a(i), r(i), valid(i)] (r(i) the
    reward of arriving at o(i)) that start at ``start`` or later and are complete: for start i,
    (o(i), a(i), sum_{j=1..n} gamma^(j-1) reward_scale r(i+j), o(i+n), 0), kept when rows i..i+n
    are all valid. With ``terminated`` the last row ends the episode: the windows that reach it
    are cut there, get ``terminal_reward`` (discounted to their start) and terminated = 1. The
    windows of an episode that ends by its time limit with fewer than n rows left are dropped.
    Returns ((obs, act, rew, next_obs, terminated), the next start) with raw (unnormalised)
    observations."""
    k_rows = rows.shape[0]
    last = k_rows - 1
    stop = k_rows - n if not terminated else last         # starts [start, stop) are complete
    next_start = max(stop, start)
    obs, act, rew, nxt, term = [], [], [], [], []
    valid = rows[:, d + m + 1] > 0.5
    disc = gamma ** np.arange(n)
    for i in range(start, next_start):
        end = min(i + n, last)
        if not valid[i:end + 1].all():
            continue
        r = rows[i + 1:end + 1, d + m] * reward_scale
        ret = float(np.dot(disc[:r.size], r))
        cut = terminated and i + n >= last
        if cut:
            ret += gamma ** (last - i - 1) * terminal_reward
        obs.append(rows[i, :d])
        act.append(rows[i, d:d + m])
        rew.append(ret)
        nxt.append(rows[end, :d])
        term.append(1.0 if cut else 0.0)
    if not obs:
        empty = np.zeros((0, d))
        return (empty, np.zeros((0, m)), np.zeros(0), empty, np.zeros(0)), next_start
    return (np.array(obs), np.array(act), np.array(rew), np.array(nxt), np.array(term)), next_start


def embed_linear(actor, k_norm: np.ndarray, residual: float = 0.01) -> None:
    """Set a ReLU actor (Linear, ReLU, ..., Linear, Tanh) to a(o) = tanh(K o) on the normalised
    observation, plus the rest of its Glorot initialisation scaled by ``residual`` (so that every
    unit can still learn). Units 2j and 2j+1 of each hidden layer carry relu(±(K o)_j) and the
    output takes their difference: relu(x) − relu(−x) = x. Needs hidden widths ≥ 2 × actions.
    A linear actor (no hidden layer: Linear, Tanh) is set to W = K, b = 0 exactly."""
    linears = [mod for mod in actor if isinstance(mod, nn.Linear)]
    m, d = k_norm.shape
    if any(lin.out_features < 2 * m for lin in linears[:-1]):
        raise ValueError(f"init_linear needs hidden layers of at least {2 * m} units")
    k = torch.as_tensor(k_norm, dtype=linears[0].weight.dtype)
    with torch.no_grad():
        if len(linears) == 1:
            linears[0].weight.copy_(k)
            linears[0].bias.zero_()
            return
        for index, lin in enumerate(linears):
            lin.weight.mul_(residual)
            lin.bias.zero_()
            w = lin.weight
            if index == 0:
                w[0:2 * m:2, :] = k
                w[1:2 * m:2, :] = -k
            elif index < len(linears) - 1:
                w[:2 * m, :] = 0.0
                w[:2 * m, :2 * m] = torch.eye(2 * m, dtype=w.dtype)
            else:
                w[:, :2 * m] = 0.0
                for j in range(m):
                    w[j, 2 * j] = 1.0
                    w[j, 2 * j + 1] = -1.0


def write_curves(curves: list[dict[str, Any]], out_dir: str, attrs: dict[str, Any]) -> None:
    """training.csv, training.h5 (one dataset per column, attributes: seed, configuration) and
    training.png (episode reward and mean |e_udc| per episode)."""
    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=list(CURVE_FIELDS))
    w.writeheader()
    for row in curves:
        w.writerow({k: row[k] for k in CURVE_FIELDS})
    outputs.write_file(os.path.join(out_dir, "training.csv"), CURVES_CSV, text.getvalue())

    def write_h5(tmp: str) -> None:
        with h5py.File(tmp, "w") as f:
            for k in CURVE_FIELDS:
                f.create_dataset(k, data=np.array([row[k] for row in curves], dtype=float))
            for k, v in attrs.items():
                f.attrs[k] = v
    outputs.write_file(os.path.join(out_dir, "training.h5"), CURVES_H5, write_h5)
    plot_curves(curves, os.path.join(out_dir, "training.png"))


def plot_curves(curves: list[dict[str, Any]], path: str, label: str | None = None) -> None:
    """The training curves as a PNG at ``path``: episode reward and mean |e_udc| (log scale) per
    episode; ``label`` names the reward line (for a legend the caller adds)."""
    # matplotlib here, not at the top: importing the trainer (a notebook, a script) must not
    # switch the process's plotting backend to Agg, and pyplot costs ~0.5 s of start-up
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ep = [r["episode"] + 1 for r in curves]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.plot(ep, [r["reward"] for r in curves], marker=".", label=label)
    a1.set_ylabel("episode reward")
    a1.grid(True, alpha=0.3)
    a2.plot(ep, [r["udc_abs_error_mean_v"] for r in curves], marker=".")
    a2.set_ylabel("mean |U_dc* − u_dc| (V)")
    a2.set_xlabel("episode")
    a2.set_yscale("log")
    a2.grid(True, alpha=0.3)
    fig.tight_layout()
    try:
        outputs.write_file(path, outputs.FIGURES["png"], lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    finally:
        plt.close(fig)


def _vec(value, n: int, name: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"training '{name}' has {arr.size} entries but the policy has {n}")
    return arr


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def _rng_state(rng: np.random.Generator) -> str:
    return json.dumps(rng.bit_generator.state)


def _set_rng_state(rng: np.random.Generator, text: str) -> None:
    rng.bit_generator.state = json.loads(text)


__all__ = ["EpisodeRun", "ObsStats", "Trainer", "TrainingSpec", "training_spec", "parse_config_overrides", "write_curves",
           "td3_preset", "terminal_value", "SCRATCH_TD3", "SCRATCH_TRAINING", "Location"]
