"""The lean TD3 update (controllers/learning/td3_lean.py, ``update_impl: lean``) against the plain
one (torch autograd and ``torch.optim.Adam``, the independent reference): on the same fixed
batches both give the same losses, Q means and priorities at every update and the same
parameters, target parameters and Adam state afterwards, bit for bit (the lean update runs the
same tensor operations without autograd, so equality, not a tolerance, is what it promises)."""
import io

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from controllers.learning.replay import PrioritizedReplay  # noqa: E402
from controllers.learning.td3 import TD3, TD3Config  # noqa: E402

OBS_DIM, ACT_DIM = 9, 3          # the dual rectifier's agent


def _batches(n, size, seed=1):
    """Fixed random batches (float64, as a user may pass them) with some terminations, and
    importance weights; every 7th update is given no weights (uniform replay)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        batch = {"obs": rng.standard_normal((size, OBS_DIM)) * 3,
                 "action": rng.uniform(-1, 1, (size, ACT_DIM)),
                 "reward": rng.standard_normal(size) * 10,
                 "next_obs": rng.standard_normal((size, OBS_DIM)) * 3,
                 "terminated": (rng.random(size) < 0.05).astype(np.float64)}
        out.append((batch, None if k % 7 == 3 else rng.uniform(0.1, 1.0, size)))
    return out


def _pair(overrides):
    plain = TD3(OBS_DIM, ACT_DIM, TD3Config.study().with_overrides({**overrides, "update_impl": "plain"}))
    lean = TD3(OBS_DIM, ACT_DIM, TD3Config.study().with_overrides({**overrides, "update_impl": "lean"}))
    assert plain.update_impl == "plain" and lean.update_impl == "lean"
    return plain, lean


def _assert_same_state(plain, lean):
    sp, sl = plain.state_dict(), lean.state_dict()
    for key in ("actor", "critic", "actor_target", "critic_target"):
        for name, value in sp[key].items():
            assert torch.equal(value, sl[key][name]), f"{key}.{name} differs"
    for key in ("actor_opt", "critic_opt"):
        assert sp[key]["state"].keys() == sl[key]["state"].keys()
        for i, state in sp[key]["state"].items():
            for field in ("step", "exp_avg", "exp_avg_sq"):
                assert torch.equal(state[field], sl[key]["state"][i][field]), f"{key} {i} {field} differs"
    for counter in ("critic_updates", "actor_updates", "target_updates", "agent_steps"):
        assert sp[counter] == sl[counter], counter
    assert torch.equal(sp["torch_rng"], sl["torch_rng"])     # the smoothing noise drawn alike


def _run_both(plain, lean, batches, step_every=1):
    for k, (batch, w) in enumerate(batches):
        a, b = plain.update(batch, w), lean.update(batch, w)
        assert a["actor_updated"] == b["actor_updated"]
        assert a["critic_loss"] == b["critic_loss"], k
        assert a["q_mean"] == b["q_mean"], k
        assert (np.isnan(a["actor_loss"]) and np.isnan(b["actor_loss"])) or a["actor_loss"] == b["actor_loss"], k
        assert b["td_abs"].dtype == np.float32 and np.array_equal(a["td_abs"], b["td_abs"]), k
        if k % step_every == 0:
            assert plain.step() == lean.step()


CASES = {
    # the dual rectifier's two actors, study preset otherwise (L2 on all tensors, clipping 1,
    # policy delay 2, targets every 10 agent steps, PER weights, clipped double Q)
    "linear actor": {"actor_hidden": ()},
    "64-32 actor": {"actor_hidden": (64, 32)},
    # everything else the update reads: TD3+BC, the mean target, n-step gamma^n, no L2 on
    # biases, targets after each actor update, other Adam settings and smoothing
    "bc, mean target, n-step, policy-update targets": {
        "bc_alpha": 2.5, "target_q": "mean", "n_step": 3, "decay_biases": False,
        "target_update_on": "policy_update", "adam_betas": (0.8, 0.99), "adam_eps": 1e-6,
        "smooth_std": 0.3, "smooth_clip": 0.2, "weight_decay": 1e-2, "actor_lr": 3e-3},
    "no clipping, no L2, delay 3, actor starts late": {
        "grad_clip": None, "weight_decay": 0.0, "policy_delay": 3, "actor_starts": 5},
    "other sizes, batch not a power of two": {
        "hidden": (48, 40, 20), "actor_hidden": (17,), "batch_size": 300, "grad_clip": 0.05},
}


@pytest.mark.parametrize("case", list(CASES))
def test_lean_equals_plain_after_50_updates(case):
    overrides = CASES[case]
    plain, lean = _pair(overrides)
    size = overrides.get("batch_size", 512)
    _run_both(plain, lean, _batches(50, size), step_every=3)
    assert plain.actor_updates >= 10 and plain.target_updates >= 1
    _assert_same_state(plain, lean)
    # the networks moved (an update that did nothing in both would also be "equal")
    fresh = TD3(OBS_DIM, ACT_DIM, TD3Config.study().with_overrides(overrides))
    assert not torch.equal(fresh.critic.weights[1], lean.critic.weights[1])
    assert not torch.equal(fresh.actor[0].weight, lean.actor[0].weight)


def test_lean_equals_plain_on_prioritized_replay_batches():
    """The trainer's path: batches as PrioritizedReplay hands them out (float32 column views of
    one block), IS weights, new priorities from td_abs fed back between updates."""
    plain, lean = _pair({"actor_hidden": ()})
    replays = [PrioritizedReplay(5000, OBS_DIM, ACT_DIM) for _ in range(2)]
    rng = np.random.default_rng(3)
    data = (rng.standard_normal((5000, OBS_DIM)), rng.uniform(-1, 1, (5000, ACT_DIM)),
            rng.standard_normal(5000), rng.standard_normal((5000, OBS_DIM)), np.zeros(5000))
    for r in replays:
        r.add_batch(*data)
    rngs = [np.random.default_rng(4), np.random.default_rng(4)]
    for k in range(30):
        infos = []
        for agent, r, g in zip((plain, lean), replays, rngs):
            idx, w, batch = r.sample(512, 0.4, g)
            info = agent.update(batch, w)
            r.update_priorities(idx, info["td_abs"])
            agent.step()
            infos.append(info)
        assert infos[0]["critic_loss"] == infos[1]["critic_loss"], k
        assert np.array_equal(infos[0]["td_abs"], infos[1]["td_abs"]), k
    assert np.array_equal(replays[0].leaves(), replays[1].leaves())
    _assert_same_state(plain, lean)


def _saved(agent):
    """The agent's state through torch.save/torch.load, as a checkpoint file holds it (a live
    state_dict shares its tensors with the agent)."""
    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


def test_checkpoints_move_between_the_implementations():
    """A lean agent's checkpoint resumes in a plain agent (and back) and both continue alike:
    the lean update keeps the optimisers' state in torch's own format."""
    plain, lean = _pair({"actor_hidden": (64, 32)})
    batches = _batches(24, 512, seed=5)
    _run_both(plain, lean, batches[:12])
    # a lean agent that has run reloads a checkpoint: the optimiser's state tensors are new
    # ones, which the lean update must pick up (it keeps lists of them between updates)
    lean.load_state_dict(_saved(lean))
    resumed_plain = TD3(OBS_DIM, ACT_DIM, TD3Config.study().with_overrides(
        {"actor_hidden": (64, 32), "update_impl": "plain"}))
    resumed_plain.load_state_dict(_saved(lean))
    resumed_lean = TD3(OBS_DIM, ACT_DIM, TD3Config.study().with_overrides(
        {"actor_hidden": (64, 32), "update_impl": "lean"}))
    resumed_lean.load_state_dict(_saved(plain))
    _run_both(resumed_plain, resumed_lean, batches[12:])
    _run_both(plain, lean, batches[12:])
    _assert_same_state(plain, resumed_lean)
    _assert_same_state(resumed_plain, lean)


def test_auto_picks_lean_where_supported_and_lean_refuses_the_rest():
    assert TD3Config.study().update_impl == "auto"
    assert TD3(OBS_DIM, ACT_DIM, TD3Config.study()).update_impl == "lean"
    adv = TD3Config.study().with_overrides({"critic_form": "advantage"})
    assert TD3(OBS_DIM, ACT_DIM, adv).update_impl == "plain"
    with pytest.raises(ValueError, match="update_impl 'lean' supports critic_form 'plain'.*advantage"):
        adv.with_overrides({"update_impl": "lean"})
    with pytest.raises(ValueError, match="update_impl must be one of"):
        TD3Config.study().with_overrides({"update_impl": "fast"})
    with pytest.raises(ValueError, match="update_impl expects a word"):
        TD3Config.study().with_overrides({"update_impl": 1})
