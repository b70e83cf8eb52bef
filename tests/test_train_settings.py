"""Training settings that fit the plant (issue 16, point 1): the terminal value derived from the
reward's bound and the discount, the decision step (the agent block holds its action for
``action_repeat`` periods and records the mean reward), observation clipping and the random
warm-up in the block, the observation statistics estimated over the warm-up, and the scratch
preset. Every expected number comes from a hand computation, numpy, or the policy evaluated
on its own (controllers.runtime.policy.forward)."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import blocksim
from blocksim.block import ParamError
from blocksim.errors import DiagramError
from blocksim.testing import BlockHarness
from controllers.learning.td3 import TD3Config, make_actor
from controllers.learning.train import (SCRATCH_TD3, SCRATCH_TRAINING, ObsStats, Trainer, terminal_value,
                                        training_spec)
from controllers.runtime.agent import agent_views, clip_observation
from controllers.runtime.policy import Policy, forward
from test_train import DIAGRAM as _TRAIN_DIAGRAM

# The first-order plants of tests/test_train.py: x1' = -x1 + a0, x2' = -2 x2 + a1, errors
# e1 = 1 - x1, e2 = -x2, an agent at 10 ms, the unified reward -(4 e1^2 + 1 e2^2) clipped at 100.
# the trainer tests' two-loop toy diagram, with room for agent parameters (AGENT_EXTRA) and
# training keys (EXTRA), two episodes and no termination of its own
DIAGRAM = (_TRAIN_DIAGRAM.replace("integral_limit: 5}", "integral_limit: 5AGENT_EXTRA}")
           .replace("  episodes: 3\n", "  episodes: 2\n").split("  terminate:")[0] + "EXTRA")
assert "AGENT_EXTRA" in DIAGRAM and DIAGRAM.endswith("EXTRA")


def _write(tmp_path, extra: str = "", stop: float = 1.0, policy: str = "pol.npz", agent_extra: str = "",
           name: str = "d.yaml") -> str:
    path = tmp_path / name
    path.write_text(DIAGRAM.replace("STOP", repr(stop)).replace("POLICY", policy)
                    .replace("AGENT_EXTRA", agent_extra).replace("EXTRA", extra))
    return str(path)


def _policy(n_err: int = 2, n_act: int = 2, seed: int = 0, config: dict | None = None) -> Policy:
    rng = np.random.default_rng(seed)
    sizes = [2 * n_err, 8, n_act]
    ws = [rng.uniform(-1, 1, (o, i)) for i, o in zip(sizes[:-1], sizes[1:])]
    return Policy(sizes, ws, [rng.normal(0, .1, o) for o in sizes[1:]], hidden_activation="relu",
                  obs_mean=[0.1, -0.2, 0.0, 0.05], obs_std=[1, 1, .5, .5], action_scale=[2, 3],
                  action_offset=[0.5, -1.0], config=config or {})


# -- terminal value ------------------------------------------------------------------------------

def test_terminal_value_is_the_discounted_worst_reward_for_ever():
    # the study's shaped reward: 12 x 3^2 = 108 at worst; at gamma 0.995 and scale 1:
    # 108 / 0.005 = 21,600 (the probe's figure); the scratch preset (x 0.01, gamma 0.98): 1.08 / 0.02 = 54
    assert terminal_value(108.0, 1.0, 0.995) == pytest.approx(-21_600.0, rel=1e-12)
    assert terminal_value(108.0, 0.01, 0.98) == pytest.approx(-54.0, rel=1e-12)
    # the sum it stands for: sum_k gamma^k (-scale max|r|) over a long horizon
    gamma, worst = 0.98, -0.01 * 108.0
    assert terminal_value(108.0, 0.01, gamma) == pytest.approx(sum(worst * gamma ** k for k in range(5000)), rel=1e-9)
    with pytest.raises(ValueError, match="gamma < 1"):
        terminal_value(108.0, 1.0, 1.0)


@pytest.mark.parametrize("shaped, n_i, clip, q_udc, q_i, want, attained", [
    (True, 2, 3.0, 8.0, 2.0, 108.0, True),        # 9 x (Q1 + 2 (12 - Q1)/2) = 9 x 12 whatever Q1
    (True, 1, 3.0, 8.0, 2.0, 108.0, True),        # 9 x (6 + Q1/2), largest at Q1 = 12
    # 9 x (18 - Q1/2), largest at Q1 = 8, i.e. at zero voltage error, where the voltage term is 0:
    # a bound, not reached (the block's worst is 108 here)
    (True, 3, 3.0, 8.0, 2.0, 126.0, False),
    (False, 1, 100.0, 4.0, 1.0, 50_000.0, True),  # 100^2 x (4 + 1)
])
def test_reward_bound_is_the_largest_reward_the_block_gives(shaped, n_i, clip, q_udc, q_i, want, attained):
    h = BlockHarness("controllers.Reward", {"shaped": shaped, "error_clip": clip, "q_udc": q_udc, "q_i": q_i},
                     in_widths={"e_udc": 1, "e_i": n_i})
    assert h.block.max_abs_reward(n_i) == pytest.approx(want, rel=1e-12)
    # the block's reward over errors from zero to far beyond the clip never exceeds it, and reaches it
    worst = 0.0
    for e_v in (0.0, 5.0, 30.0, 59.4, 60.0, 150.0, 300.0, 1e4, 1e6):
        for e_a in (0.0, 50.0, 300.0, 1e6):
            r = h.output(0.0, [e_v] + [e_a] * n_i)[0]
            assert -r <= want * (1 + 1e-12)
            worst = max(worst, -r)
    assert (worst == pytest.approx(want, rel=1e-9)) == attained


def test_terminal_reward_auto_uses_the_reward_blocks_bound_the_scale_and_gamma(tmp_path):
    _policy().save(str(tmp_path / "unused.npz"))
    path = _write(tmp_path, "  reward_scale: 0.1\n  terminal_reward: auto\n  terminate: {obs: 2, limit: 0.1}\n",
                  policy="unused.npz")
    text = open(path).read().replace("buffer_size: 5000}", "buffer_size: 5000, gamma: 0.9}")
    open(path, "w").write(text)
    tr = Trainer(path, str(tmp_path / "o"), seed=0, episodes=1)
    # unified reward, clip 100, q_udc 4, q_i 1, one current: max|r| = 1e4 x 5; x 0.1 / (1 - 0.9)
    assert tr.terminal_reward == pytest.approx(-0.1 * 50_000.0 / 0.1, rel=1e-12)
    tr.train(progress=False)
    assert tr.curves[0]["terminated"]                    # the integral of e1 (about 1) passes 0.1
    rep = tr.replay
    n = len(rep)
    # the terminal transition's reward: its scaled reward plus the terminal value, in the same units
    e = rep.next_obs[n - 1].astype(float) * np.array([1, 1, .5, .5])
    want = 0.1 * -(4 * e[0] ** 2 + e[1] ** 2) + tr.terminal_reward
    assert rep.terminated[n - 1] == 1.0
    assert rep.reward[n - 1] == pytest.approx(want, rel=1e-5)
    # an explicit bound replaces the block's
    path_text = open(path).read().replace("terminal_reward: auto", "terminal_reward: auto\n  reward_bound: 2")
    open(path, "w").write(path_text)
    assert Trainer(path, str(tmp_path / "o2"), seed=0, episodes=1).terminal_reward == pytest.approx(-0.1 * 2 / 0.1)


# -- the decision step in the block ----------------------------------------------------------------

def _agent(tmp_path, repeat: int, config: dict | None = None, hold: bool = True, mode: str = "explore",
           record: int = 30) -> tuple[BlockHarness, Policy]:
    pol = _policy(config=config)
    pol.save(str(tmp_path / "agent.npz"))
    params = {"policy": str(tmp_path / "agent.npz"), "record_steps": record, "mode": mode,
              "action_repeat": repeat, "integral_limit": 1e6}
    if hold:
        params["hold"] = "level"
    h = BlockHarness("controllers.DRLAgent", params, in_widths={"error": 2, "hold": 1, "reward": 1},
                     period_s=0.01)
    return h, pol


def test_action_repeat_holds_the_decision_and_records_the_mean_reward(tmp_path):
    repeat, hits = 3, 13
    h, pol = _agent(tmp_path, repeat)
    lay = h.block.layout()
    noise = np.random.default_rng(1).normal(0, 0.2, (30, 2))
    h.p[lay["noise"]] = noise.reshape(-1)
    rng = np.random.default_rng(2)
    errors = rng.normal(0, 1, (hits, 2))
    rewards = rng.uniform(-5, 0, hits)
    hold = np.zeros(hits)
    hold[7] = 1.0                                        # a hold inside the third decision's window
    integral = np.zeros(2)
    decisions, held_action, want_rows = [], None, []
    window: list[float] = []
    phase = 0
    for k in range(hits):
        u = np.concatenate([errors[k], [hold[k]], [rewards[k]]])
        y = h.output(k * 0.01, u)
        obs = np.concatenate([errors[k], 0 * integral if hold[k] else integral])
        if hold[k]:
            np.testing.assert_array_equal(y[:2], 0.0)
            want_rows.append((obs, np.zeros(2), (sum(window) + rewards[k]) / repeat, 0.0))
            window, phase = [], 0
        elif phase == 0:                                 # a decision: policy + the noise of its row
            row = len(want_rows)
            a = np.clip((forward(pol, obs) - pol.action_offset) / pol.action_scale + noise[row], -1, 1)
            held_action = pol.action_offset + pol.action_scale * a
            np.testing.assert_allclose(y[:2], held_action, rtol=0, atol=1e-12)
            want_rows.append((obs, a, (sum(window) + rewards[k]) / repeat, 1.0))
            decisions.append(k)
            window, phase = [], 1 % repeat
        else:                                            # between decisions: the same action, exactly
            np.testing.assert_array_equal(y[:2], held_action)
            window.append(rewards[k])
            phase = (phase + 1) % repeat
        h.update(k * 0.01, u)
        integral = np.zeros(2) if hold[k] else integral + 0.01 * errors[k]
    assert decisions == [0, 3, 6, 8, 11]                 # the hold at hit 7 restarts the decision grid at 8
    n_rows = int(h.z[lay["count"]][0])
    rec = h.z[lay["record"]].reshape(30, h.block.row_length)[:n_rows]
    assert n_rows == len(want_rows) == 6
    for got, (obs, a, r, valid) in zip(rec, want_rows):
        np.testing.assert_allclose(got[:4], obs, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[4:6], a, rtol=0, atol=1e-12)
        assert got[6] == pytest.approx(r, rel=1e-12, abs=1e-15)
        assert got[7] == valid
    # decision 1 (hit 3) ends the window of hits 1, 2, 3: its reward is their mean
    assert rec[1, 6] == pytest.approx(rewards[1:4].mean(), rel=1e-12)


def test_action_repeat_one_records_every_hit_with_its_own_reward(tmp_path):
    h, pol = _agent(tmp_path, 1, mode="policy", hold=False)
    lay = h.block.layout()
    rng = np.random.default_rng(3)
    integral = np.zeros(2)
    for k in range(6):
        e, r = rng.normal(0, 1, 2), float(rng.uniform(-3, 0))
        y = h.output(k * 0.01, np.concatenate([e, [r]]))
        np.testing.assert_allclose(y[:2], forward(pol, np.concatenate([e, integral])), rtol=0, atol=1e-12)
        h.update(k * 0.01, np.concatenate([e, [r]]))
        row = h.z[lay["record"]].reshape(30, h.block.row_length)[k]
        assert row[6] == r                               # exactly the reward input, not a mean
        integral = integral + 0.01 * e
    assert h.z[lay["count"]][0] == 6


def test_the_warm_ups_rows_are_the_actions_themselves(tmp_path):
    h, pol = _agent(tmp_path, 1, hold=False)
    lay = h.block.layout()
    table = np.array([[0.3, -0.7], [1.8, -2.5], [0.1, 0.2], [0.0, 0.0]])
    h.p[lay["noise"]][:8] = table.reshape(-1)
    h.p[lay["random_rows"]] = 2.0                          # the first two rows: uniform random actions
    e = np.array([0.4, -0.3])
    for k in range(3):
        y = h.output(k * 0.01, np.concatenate([e, [0.0]]))
        if k < 2:
            want = pol.action_offset + pol.action_scale * np.clip(table[k], -1, 1)
        else:                                              # after the warm-up: the policy plus noise
            obs = np.concatenate([e, 0.01 * k * e])
            want = pol.action_offset + pol.action_scale * np.clip(
                (forward(pol, obs) - pol.action_offset) / pol.action_scale + table[k], -1, 1)
        np.testing.assert_allclose(y[:2], want, rtol=0, atol=1e-12)
        h.update(k * 0.01, np.concatenate([e, [0.0]]))


def test_obs_clip_of_the_policy_file_bounds_the_normalised_observation(tmp_path):
    h, pol = _agent(tmp_path, 1, config={"obs_clip": 0.5}, mode="policy", hold=False)
    assert h.block.obs_clip == 0.5
    e = np.array([3.0, -0.2])                              # e1 normalised: 2.9 > 0.5; e2: 0 within
    y = h.output(0.0, np.concatenate([e, [0.0]]))
    obs = np.concatenate([e, [0.0, 0.0]])
    clipped = np.array([0.1 + 0.5, -0.2, 0.0, 0.0])         # mean + 0.5 std for e1 (and e2 untouched)
    np.testing.assert_allclose(clip_observation(obs, pol.obs_mean, pol.obs_std, 0.5), clipped, rtol=0, atol=1e-15)
    np.testing.assert_allclose(y[:2], forward(pol, clipped), rtol=0, atol=1e-12)
    assert np.max(np.abs(forward(pol, obs) - y[:2])) > 1e-3   # unclipped it would be something else
    np.testing.assert_array_equal(y[2:], obs)                 # the obs output stays raw


def test_the_policy_files_action_repeat_is_how_the_block_runs(tmp_path):
    pol = _policy(config={"action_repeat": 4})
    pol.save(str(tmp_path / "p4.npz"))
    base = {"policy": str(tmp_path / "p4.npz"), "record_steps": 5}
    h = BlockHarness("controllers.DRLAgent", base, in_widths={"error": 2, "reward": 1}, period_s=0.01)
    assert h.block.action_repeat == 4                        # 0 (the default): the policy's
    assert BlockHarness("controllers.DRLAgent", {**base, "action_repeat": 4}, in_widths={"error": 2, "reward": 1},
                        period_s=0.01).block.action_repeat == 4
    with pytest.raises(ParamError, match="trained to decide every 4 agent periods"):
        BlockHarness("controllers.DRLAgent", {**base, "action_repeat": 2}, in_widths={"error": 2, "reward": 1},
                     period_s=0.01)
    _policy().save(str(tmp_path / "old.npz"))                 # a file that records nothing runs at 1
    assert BlockHarness("controllers.DRLAgent", {**base, "policy": str(tmp_path / "old.npz")},
                        in_widths={"error": 2, "reward": 1}, period_s=0.01).block.action_repeat == 1
    _policy(config={"action_repeat": 0}).save(str(tmp_path / "bad.npz"))
    with pytest.raises(ParamError, match="action_repeat' must be a positive integer"):
        BlockHarness("controllers.DRLAgent", {**base, "policy": str(tmp_path / "bad.npz")},
                     in_widths={"error": 2, "reward": 1}, period_s=0.01)


def test_a_compiled_diagram_holds_the_action_for_the_repeat(tmp_path):
    pol = _policy(config={"action_repeat": 3})
    pol.save(str(tmp_path / "pol.npz"))
    r = blocksim.load(_write(tmp_path, stop=0.2)).compile().run(log=None)
    act, obs = r["agent.action"], r["agent.obs"]
    hits = np.arange(0, 200, 10)                             # base step 1 ms, agent 10 ms
    for j, k in enumerate(hits):
        if j % 3 == 0:
            np.testing.assert_allclose(act[k], forward(pol, obs[k]), rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(act[k], act[hits[j - j % 3]])


# -- the trainer ---------------------------------------------------------------------------------

def test_obs_stats_merge_batches_as_numpy_does_over_all_of_them():
    rng = np.random.default_rng(4)
    data = rng.normal([3600.0, -2.0, 40.0], [120.0, 0.5, 1e-3], (1000, 3))
    stats = ObsStats(3)
    for lo, hi in ((0, 1), (1, 17), (17, 17), (17, 500), (500, 1000)):
        stats.add(data[lo:hi])
    mean, std = stats.mean_std()
    np.testing.assert_allclose(mean, data.mean(axis=0), rtol=1e-13)
    np.testing.assert_allclose(std, data.std(axis=0), rtol=1e-9)
    with pytest.raises(ValueError, match="no valid observation"):
        ObsStats(2).mean_std()


def test_warmup_statistics_equal_numpy_on_the_recorded_observations(tmp_path):
    _policy().save(str(tmp_path / "unused.npz"))
    path = _write(tmp_path, "  obs_norm: warmup\n  obs_clip: 2\n  warmup_decisions: 60\n", stop=1.0,
                  policy="unused.npz")
    tr = Trainer(path, str(tmp_path / "o"), seed=5, episodes=1)
    recorded: list[np.ndarray] = []
    advance = tr.sim.advance

    def spy(steps):                                          # the rows the block recorded, as it recorded them
        advance(steps)
        recorded.append(tr._z_record[:int(tr._z_count[0])].copy())
    tr.sim.advance = spy
    tr.train(progress=False)
    rows = np.vstack(recorded)
    assert rows.shape[0] == 100                              # 1 s of 10 ms decisions, nothing held or terminated
    warm = rows[:60]
    mean, std = warm[:, :4].mean(axis=0), warm[:, :4].std(axis=0)
    np.testing.assert_allclose(tr.obs_mean, mean, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tr.obs_std, std, rtol=1e-9)
    # the warm-up acted at random: its actions are no policy's (uniform in [-1, 1], spread out)
    assert np.all(np.abs(warm[:, 4:6]) <= 1.0) and warm[:, 4:6].std() > 0.4
    # the replay holds every transition normalised and clipped with the frozen statistics
    n = len(tr.replay)
    assert n == 99
    want = np.clip((rows[:-1, :4] - mean) / std, -2.0, 2.0)
    np.testing.assert_allclose(tr.replay.obs[:n], want, rtol=1e-5, atol=1e-5)
    assert np.abs(want).max() == pytest.approx(2.0)          # the clip is reached on this run
    # the policy file and the block normalise with them, and clip as they were trained to
    pol = Policy.load(str(tmp_path / "o" / "policy.npz"))
    np.testing.assert_array_equal(pol.obs_mean, tr.obs_mean)
    np.testing.assert_array_equal(pol.obs_std, tr.obs_std)
    assert pol.config["obs_clip"] == 2.0 and pol.config["action_repeat"] == 1
    np.testing.assert_array_equal(agent_views(tr.sim, "agent")["policy"][1:5], tr.obs_mean)
    # no update before the warm-up's end (at the end of the chunk that completes its 60 decisions),
    # one per transition after it
    assert tr.warmup_over and tr.warmup_valid == 60
    assert tr.curves[0]["updates"] == 99 - 60 + 1


def test_a_decision_period_holds_the_action_and_the_run_deploys_with_it(tmp_path):
    _policy().save(str(tmp_path / "unused.npz"))
    path = _write(tmp_path, "  decision_period_s: 0.03\n", stop=0.6, policy="unused.npz")
    tr = Trainer(path, str(tmp_path / "o"), seed=0, episodes=1)
    assert tr.action_repeat == 3
    tr.train(progress=False)
    assert tr.td3.agent_steps == 20                          # 60 hits, one decision every 3
    n = len(tr.replay)
    assert n == 19
    # consecutive decisions: each next_obs is the following transition's obs
    np.testing.assert_allclose(tr.replay.next_obs[:n - 1], tr.replay.obs[1:n], atol=1e-6)
    pol = Policy.load(str(tmp_path / "o" / "policy.npz"))
    assert pol.config["action_repeat"] == 3
    # blocksim run with the trained policy decides every 3 periods without being told
    sim = blocksim.load(path, {"agent.policy": str(tmp_path / "o" / "policy.npz")}).compile()
    assert agent_views(sim, "agent")["repeat"][0] == 3.0
    text = open(path).read().replace("decision_period_s: 0.03", "decision_period_s: 0.025")
    open(path, "w").write(text)
    with pytest.raises(DiagramError, match="not a multiple of the agent's period"):
        Trainer(path, str(tmp_path / "o2"), seed=0, episodes=1)
    bad = _write(tmp_path, "  decision_period_s: 0.03\n", policy="unused.npz", agent_extra=", action_repeat: 2",
                 name="bad.yaml")
    with pytest.raises(DiagramError, match="action_repeat = 2 but training 'decision_period_s'"):
        Trainer(bad, str(tmp_path / "o3"), seed=0, episodes=1)


def test_from_scratch_uses_the_scratch_preset_and_preset_study_the_study(tmp_path):
    _policy().save(str(tmp_path / "unused.npz"))
    path = _write(tmp_path, "  reward_scale: 1.0\n  terminal_reward: -10\n  terminate: {obs: 0, limit: 3}\n",
                  policy="unused.npz")
    scratch = Trainer(path, str(tmp_path / "s"), seed=0, episodes=1, from_scratch=True)
    assert scratch.spec.preset == "scratch"
    want = TD3Config.study().with_overrides(SCRATCH_TD3)
    assert scratch.cfg == want                              # the section's config (a warm start's) is ignored
    assert (want.gamma, want.explore_std, want.explore_std_decay, want.hidden, want.learning_starts) == \
        (0.98, 0.1, 0.0, (128, 128), 2000)
    assert want.critic_lr >= want.actor_lr
    for key, value in SCRATCH_TRAINING.items():
        assert getattr(scratch.spec, key) == value, key
    assert scratch.action_repeat == 1                       # 5 ms on a 10 ms agent: one period per decision
    assert scratch.terminal_reward == pytest.approx(-0.01 * 50_000.0 / 0.02)
    study = Trainer(path, str(tmp_path / "t"), seed=0, episodes=1, from_scratch=True, preset="study")
    assert study.cfg == TD3Config.study().with_overrides({"hidden": (16, 16)})   # the study's method, as before
    assert (study.spec.reward_scale, study.terminal_reward, study.action_repeat) == (1.0, -10.0, 1)
    # a section that names the preset keeps its own settings over the preset's
    named = _write(tmp_path, "  preset: scratch\n  reward_scale: 0.5\n", policy="unused.npz", name="named.yaml")
    tr = Trainer(named, str(tmp_path / "n"), seed=0, episodes=1)
    assert tr.spec.reward_scale == 0.5 and tr.spec.obs_norm == "warmup" and tr.cfg.gamma == 0.98


def test_actor_out_scale_shrinks_only_the_last_layer():
    plain = make_actor(6, 2, (16, 16), torch.Generator().manual_seed(3))
    small = make_actor(6, 2, (16, 16), torch.Generator().manual_seed(3), out_scale=0.1)
    wp, ws = [m.weight for m in plain if hasattr(m, "weight")], [m.weight for m in small if hasattr(m, "weight")]
    assert torch.equal(wp[0], ws[0]) and torch.equal(wp[1], ws[1])
    torch.testing.assert_close(ws[2], 0.1 * wp[2], rtol=1e-6, atol=0)


@pytest.mark.parametrize("entry, named", [
    ("terminal_reward: sometimes", "terminal_reward' must be a number or 'auto"),
    ("terminal_reward: [1, 2]", "terminal_reward' must be a number or 'auto"),
    ("obs_norm: running", "obs_norm"),
    ("obs_clip: -1", "obs_clip"),
    ("warmup_decisions: -3", "warmup_decisions"),
    ("decision_period_s: 0", "decision_period_s"),
    ("reward_bound: 0", "reward_bound"),
    ("preset: fast", "preset"),
])
def test_a_bad_setting_is_named_at_its_line(tmp_path, entry, named):
    path = _write(tmp_path, f"  {entry}\n", policy="unused.npz")
    line = open(path).read().splitlines().index(f"  {entry}") + 1
    with pytest.raises(DiagramError, match=rf"d\.yaml:{line}:\d+: .*{named}"):
        training_spec(path)


def test_a_run_resumed_inside_the_warm_up_continues_it_bit_for_bit(tmp_path):
    _policy().save(str(tmp_path / "unused.npz"))
    # 30 decisions an episode, a warm-up of 50: the checkpoint after episode 1 is inside it
    path = _write(tmp_path, "  obs_norm: warmup\n  obs_clip: 3\n  warmup_decisions: 50\n  decision_period_s: 0.02\n",
                  stop=0.6, policy="unused.npz")

    def run(out, episodes, resume=None):
        tr = Trainer(path, str(tmp_path / out), seed=2, episodes=episodes)
        if resume:
            tr.load_checkpoint(resume)
        tr.train(progress=False)
        return tr
    full = run("full", 3)
    run("part", 1)
    resumed = run("resumed", 3, resume=str(tmp_path / "part" / "checkpoint.pt"))
    assert full.curves[0]["updates"] == 0 and full.curves[-1]["updates"] > 0
    for key in ("reward", "critic_loss", "transitions", "updates"):      # (nan: no update in the episode)
        np.testing.assert_array_equal([c[key] for c in resumed.curves], [c[key] for c in full.curves], key)
    np.testing.assert_array_equal(resumed.obs_mean, full.obs_mean)
    np.testing.assert_array_equal(resumed.obs_std, full.obs_std)
    a = Policy.load(str(tmp_path / "full" / "policy.npz"))
    b = Policy.load(str(tmp_path / "resumed" / "policy.npz"))
    assert all(np.array_equal(x, y) for x, y in zip(a.weights + a.biases, b.weights + b.biases))
