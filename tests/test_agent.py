"""The DRL agent block: its actions inside a compiled diagram equal the policy evaluated on the
observation built independently here (errors and their running integrals)."""
from __future__ import annotations

import numpy as np
import pytest

import blocksim
from blocksim.errors import DiagramError
from controllers.runtime.policy import Policy, forward


def _policy(n_err: int, n_act: int, seed: int = 0) -> Policy:
    rng = np.random.default_rng(seed)
    sizes = [2 * n_err, 16, 8, n_act]
    ws = [rng.uniform(-1, 1, (o, i)) * np.sqrt(6 / (i + o)) for i, o in zip(sizes[:-1], sizes[1:])]
    bs = [rng.normal(0, 0.1, o) for o in sizes[1:]]
    return Policy(layer_sizes=sizes, weights=ws, biases=bs, hidden_activation="relu",
                  obs_mean=rng.normal(0, 0.1, 2 * n_err), obs_std=rng.uniform(0.5, 2.0, 2 * n_err),
                  action_scale=rng.uniform(10, 100, n_act), action_offset=rng.normal(0, 1, n_act))


DIAGRAM = """
blocksim: 1
name: agent_test
solver: {method: ode4, dt: 1.0e-4, stop_time: 0.05}
blocks:
  e1:  {type: sources.Sine, params: {amplitude: 2.0, frequency_hz: 30}}
  e2:  {type: sources.Sine, params: {amplitude: 0.5, frequency_hz: 70, phase_rad: 1.0}}
  mux: {type: routing.Mux, params: {n_inputs: 2}}
  agent: {type: controllers.DRLAgent, params: {policy: POLICY, integral_limit: LIMIT}, sample_time: 1.0e-3}
connections:
  - e1.y -> mux.u1
  - e2.y -> mux.u2
  - mux.y -> agent.error
log:
  signals: [mux.y, agent.action, agent.obs]
"""


@pytest.mark.parametrize("limit", [1e6, 0.004])
def test_agent_actions_equal_the_policy_on_errors_and_integrals(tmp_path, limit):
    pol = _policy(2, 3)
    pol.save(str(tmp_path / "pi.npz"))
    text = DIAGRAM.replace("POLICY", "pi.npz").replace("LIMIT", repr(limit))
    (tmp_path / "d.yaml").write_text(text)
    r = blocksim.load(str(tmp_path / "d.yaml")).compile().run(log=None)
    t, e, act, obs = r.time, r["mux.y"], r["agent.action"], r["agent.obs"]
    hits = np.nonzero(np.isclose(np.mod(t + 1e-12, 1e-3), 0.0, atol=1e-9))[0]      # the 1 ms hits
    integral = np.zeros(2)
    for k in hits:
        want_obs = np.concatenate([e[k], integral])
        np.testing.assert_allclose(obs[k], want_obs, rtol=0, atol=1e-12)
        np.testing.assert_allclose(act[k], forward(pol, want_obs), rtol=0, atol=1e-9)
        integral = np.clip(integral + 1e-3 * e[k], -limit, limit)
    # held between hits
    assert np.array_equal(act[hits[3] + 1], act[hits[3]])
    if limit < 1:
        assert np.max(np.abs(obs[:, 2:])) == pytest.approx(limit)


def test_agent_errors(tmp_path):
    (tmp_path / "d.yaml").write_text(DIAGRAM.replace("POLICY", "missing.npz").replace("LIMIT", "1.0"))
    with pytest.raises(DiagramError, match=r"d\.yaml:\d+:\d+: .*agent.*no policy file .*missing\.npz"):
        blocksim.load(str(tmp_path / "d.yaml")).compile()
    _policy(3, 3).save(str(tmp_path / "three.npz"))
    (tmp_path / "d3.yaml").write_text(DIAGRAM.replace("POLICY", "three.npz").replace("LIMIT", "1.0"))
    with pytest.raises(DiagramError, match="policy expects 3"):
        blocksim.load(str(tmp_path / "d3.yaml")).compile()
