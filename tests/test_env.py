"""The Gymnasium environment over a diagram: Gymnasium's and Stable-Baselines3's checkers pass,
and a step advances the plant exactly as the closed-form solution of its equations says."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from blocksim.errors import DiagramError
from controllers.learning.env import DiagramEnv

from test_train import _policy, _write

INPORT = """
blocksim: 1
name: env_first_order
solver: {method: ode4, dt: 1.0e-3, stop_time: 0.5}
parameters: {period: 0.01}
blocks:
  u:     {type: ports.Inport, params: {width: 1}}
  plant: {type: continuous.TransferFunction, params: {num: [1], den: [1, 1]}}
  cost:  {type: math.MathFunction, params: {function: square}}
  r:     {type: math.Gain, params: {k: -1}}
connections:
  - u.y -> plant.u
  - plant.y -> cost.u
  - cost.y -> r.u
environment:
  observation: [plant.y]
  action: u
  low: -2
  high: 2
  reward: r.y
  period_s: period
"""


def _inport_env(tmp_path, text=INPORT):
    path = tmp_path / "env.yaml"
    path.write_text(text)
    return DiagramEnv(str(path))


def test_gymnasium_and_sb3_checkers_pass(tmp_path):
    from gymnasium.utils.env_checker import check_env
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    _policy().save(str(tmp_path / "pol.npz"))
    for env in (_inport_env(tmp_path), DiagramEnv(_write(tmp_path, stop=0.3))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # the unbounded Box warning: observations are unbounded
            check_env(env, skip_render_check=True)
            sb3.check_env(env, warn=False)


def test_step_follows_the_plant(tmp_path):
    env = _inport_env(tmp_path)
    obs, _ = env.reset(seed=0)
    assert obs[0] == 0.0
    x, total = 0.0, 0
    for k in range(50):
        a = 1.5 * math.sin(0.3 * k)
        obs, r, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        x = a + (x - a) * math.exp(-0.01)          # x' = -x + a held for 10 ms, exactly
        assert obs[0] == pytest.approx(x, abs=1e-6)
        assert r == pytest.approx(-x * x, abs=1e-6)
        assert not term
        total += 1
        if trunc:
            break
    assert total == 50 and trunc                    # 0.5 s of 10 ms steps, then truncation
    obs, r, *_ = env.step(np.array([9.0], dtype=np.float32))   # clipped to the high bound 2
    assert env.sim.signal("u.y")[0] == 2.0


def test_agent_action_env_terminates_on_the_limit(tmp_path):
    _policy().save(str(tmp_path / "pol.npz"))
    env = DiagramEnv(_write(tmp_path, stop=2.0))
    env.reset(seed=1)
    term = False
    for _ in range(200):           # pushing x1 to -2: e1 = 1 - x1 grows past the limit 2.5
        _, _, term, trunc, _ = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        if term:
            break
    assert term and abs(env.sim.signal("err.y")[0]) > 2.5


def test_environment_section_errors(tmp_path):
    with pytest.raises(DiagramError, match=r"env\.yaml:\d+:\d+: .*'plant' is a continuous.TransferFunction"):
        _inport_env(tmp_path, INPORT.replace("action: u", "action: plant"))
    with pytest.raises(DiagramError, match=r"env\.yaml:\d+:\d+: .*unknown key 'rewards'"):
        _inport_env(tmp_path, INPORT.replace("reward: r.y", "rewards: r.y"))
    with pytest.raises(DiagramError, match="not a multiple of the base step"):
        _inport_env(tmp_path, INPORT.replace("period: 0.01", "period: 0.0105"))
