"""A Gymnasium environment made from any diagram that names its observation, action and reward
in an ``environment:`` section::

    environment:
      observation: [agent.obs]        # signals, concatenated (block.port, sub/block.port[k])
      action: agent                   # a controllers.DRLAgent block (driven in 'external' mode,
                                      # actions in [-1, 1] scaled by its policy file), or a
                                      # ports.Inport block (actions in [low, high])
      low: -1                         # Inport actions only: bounds, a number or one per element
      high: 1
      reward: reward.r                # a signal of width 1
      period_s: ts_agent_s            # seconds per step: a number or a diagram parameter
      obs_mean: [...]                 # optional normalisation of the observation
      obs_std: [...]
      reward_scale: 0.01              # optional: the reward returned is the signal times this
      terminate: {obs: 0, limit: 500} # optional: terminated when |obs[i]| (raw) exceeds limit
      terminal_reward: -100           # optional: added to the reward of the terminating step

One :meth:`DiagramEnv.step` writes the action, advances the compiled schedule by ``period_s``
and returns the observation and reward signals at the new time. An episode is the diagram's
(or the scenario's) stop time; its end is a truncation. :meth:`reset` draws the scenario's
random parameters from the seed, as ``blocksim run --seed`` does.
"""
from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np

import blocksim
from blocksim.errors import DiagramError, Location
from blocksim.params import ScopeEvaluator
from blocksim.scenarios import draw_scenario
from blocksim.yamlio import key_loc, value_loc

from controllers.runtime.agent import agent_views

ENV_KEYS = ("observation", "action", "low", "high", "reward", "period_s", "obs_mean", "obs_std", "reward_scale",
            "terminate", "terminal_reward")


class DiagramEnv(gym.Env):
    """Gymnasium environment over a compiled blocksim diagram (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(self, diagram: str, scenario: str | None = None, overrides: dict[str, Any] | None = None,
                 seed: int | None = None) -> None:
        super().__init__()
        self.diagram = os.path.abspath(diagram)
        self.scenario = scenario
        self.overrides = dict(overrides or {})
        probe = blocksim.load(self.diagram, self.overrides, scenario=scenario)
        sec = probe.sections.get("environment")
        top = probe.loc
        if not isinstance(sec, dict):
            raise DiagramError(f"diagram '{probe.name}' has no 'environment' section (it names the observation, "
                               "action and reward signals; see controllers/learning/env.py)", top)
        for key in sec:
            if key not in ENV_KEYS:
                raise DiagramError(f"unknown key '{key}' in 'environment' (known: {', '.join(ENV_KEYS)})",
                                   key_loc(sec, key, top))
        for key in ("observation", "action", "reward", "period_s"):
            if key not in sec:
                raise DiagramError(f"'environment' needs '{key}'", top)
        action = sec["action"]
        if not isinstance(action, str) or action not in probe.blocks:
            raise DiagramError(f"environment 'action': '{action}' is not a block of this diagram",
                               value_loc(sec, "action", top))
        kind = probe.blocks[action].cls.type_name
        if kind not in ("controllers.DRLAgent", "ports.Inport"):
            raise DiagramError(f"environment 'action': block '{action}' is a {kind}; it must be a "
                               "controllers.DRLAgent or a ports.Inport", value_loc(sec, "action", top))
        self._action_block = action
        self._agent_action = kind == "controllers.DRLAgent"
        if self._agent_action:
            self.overrides[f"{action}.mode"] = "external"
        self.model = blocksim.load(self.diagram, self.overrides, scenario=scenario, seed=seed)
        self.sim = self.model.compile()
        sim = self.sim

        names = sec["observation"] if isinstance(sec["observation"], list) else [sec["observation"]]
        self._obs_slices = []
        for name in names:
            try:
                sl = sim._signal_slice(str(name))
            except KeyError as exc:
                raise DiagramError(f"environment 'observation': {exc.args[0]}", value_loc(sec, "observation", top)) \
                    from None
            self._obs_slices.append(sl)
        try:
            self._reward_slice = sim._signal_slice(str(sec["reward"]))
        except KeyError as exc:
            raise DiagramError(f"environment 'reward': {exc.args[0]}", value_loc(sec, "reward", top)) from None
        if self._reward_slice.stop - self._reward_slice.start != 1:
            raise DiagramError("environment 'reward' must be a signal of width 1", value_loc(sec, "reward", top))
        n_obs = sum(s.stop - s.start for s in self._obs_slices)

        period = sec["period_s"]
        if isinstance(period, str):
            period = _parameter_value(self.model, period, value_loc(sec, "period_s", top))
        if isinstance(period, bool) or not isinstance(period, (int, float)) or period <= 0:
            raise DiagramError(f"environment 'period_s' must be a positive number, got {period!r}",
                               value_loc(sec, "period_s", top))
        ratio = float(period) / sim.dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise DiagramError(f"environment 'period_s' = {period} s is not a multiple of the base step {sim.dt} s",
                               value_loc(sec, "period_s", top))
        self.period_s = float(period)
        self._steps_per_period = int(round(ratio))
        self.max_steps = int(round(float(self.model.solver["stop_time"]) / self.period_s))

        node = sim._by_path[action]
        if self._agent_action:
            self._ext = agent_views(sim, action)["external"]
            n_act = self._ext.size
            low, high = -np.ones(n_act), np.ones(n_act)
        else:
            n_act = node.y_slice[1] - node.y_slice[0]
            self._ext = None
            low = _vector(sec.get("low", -1.0), n_act, "low", sec, top)
            high = _vector(sec.get("high", 1.0), n_act, "high", sec, top)
        self.obs_mean = _vector(sec.get("obs_mean", 0.0), n_obs, "obs_mean", sec, top)
        self.obs_std = np.maximum(_vector(sec.get("obs_std", 1.0), n_obs, "obs_std", sec, top), 1e-12)
        self.reward_scale = float(sec.get("reward_scale", 1.0))
        self.terminal_reward = float(sec.get("terminal_reward", 0.0))
        term = sec.get("terminate")
        if term is not None:
            if not isinstance(term, dict) or not isinstance(term.get("obs"), int) or \
                    not isinstance(term.get("limit"), (int, float)) or not 0 <= term["obs"] < n_obs:
                raise DiagramError("environment 'terminate' must be {obs: INDEX, limit: NUMBER}",
                                   value_loc(sec, "terminate", top))
            self._term = (int(term["obs"]), float(term["limit"]))
        else:
            self._term = None
        self.action_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float32)
        self._steps = 0

    # -- helpers -----------------------------------------------------------------------------
    def _raw_obs(self) -> np.ndarray:
        return np.concatenate([self.sim.sig[s] for s in self._obs_slices])

    def _obs(self, raw: np.ndarray) -> np.ndarray:
        return ((raw - self.obs_mean) / self.obs_std).astype(np.float32)

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None and self.model.scenario:
            drawn = draw_scenario(self.model.scenario["file"], seed)
            if drawn:
                self.sim.set_params(drawn)
        self.sim.reset(seed if seed is not None else self.sim.seed)
        self._steps = 0
        if self._ext is not None:
            self._ext[:] = 0.0
        raw = self._raw_obs()
        return self._obs(raw), {"t": self.sim.t}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), self.action_space.low, self.action_space.high)
        if self._ext is not None:
            self._ext[:] = a
        else:
            self.sim.set_input(self._action_block, a)
        self.sim.advance(self._steps_per_period)
        self._steps += 1
        raw = self._raw_obs()
        reward = float(self.sim.sig[self._reward_slice][0]) * self.reward_scale
        terminated = bool(self._term is not None and abs(raw[self._term[0]]) > self._term[1])
        if terminated:
            reward += self.terminal_reward
        truncated = self._steps >= self.max_steps
        return self._obs(raw), reward, terminated, truncated, {"t": self.sim.t}


def _vector(value: Any, n: int, name: str, sec: dict, top: Location) -> np.ndarray:
    arr = np.array(value, dtype=float) if not isinstance(value, str) else None
    if arr is not None and arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr is None or arr.shape != (n,):
        raise DiagramError(f"environment '{name}' must be a number or {n} numbers, got {value!r}",
                           value_loc(sec, name, top))
    return arr


def _parameter_value(model, name: str, loc: Location) -> float:
    """A diagram parameter's value, by name."""
    if name not in model.parameter_names():
        raise DiagramError(f"environment 'period_s': no diagram parameter '{name}'", loc)
    return ScopeEvaluator(model.overrides).values(model.scope)[name]


def make_env(diagram: str, **kwargs: Any) -> DiagramEnv:
    """``DiagramEnv(diagram, **kwargs)`` (for ``gymnasium.make``-style factories)."""
    return DiagramEnv(diagram, **kwargs)

