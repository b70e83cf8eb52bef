"""Tests of controllers/learning/td3.py: learning against a known optimum (discounted LQR), gradient
clipping and L2 semantics, noise / update schedules, exact resume."""
import io
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
scipy_linalg = pytest.importorskip("scipy.linalg")

from controllers.learning.td3 import TD3, TD3Config, TwinCritic, clip_grad_per_tensor_  # noqa: E402


# ---------------------------------------------------------------------------------------------
# (1) learning a scalar LQR problem
# ---------------------------------------------------------------------------------------------

A_PLANT, B_PLANT, R_COST = 0.9, 0.5, 0.5
GAMMA = 0.95
EPISODE = 50


class UniformReplay:
    """Plain uniform ring buffer (the test's own, independent of controllers.learning.replay)."""

    def __init__(self, cap, obs_dim, act_dim):
        self.obs = np.zeros((cap, obs_dim), np.float32)
        self.action = np.zeros((cap, act_dim), np.float32)
        self.reward = np.zeros(cap, np.float32)
        self.next_obs = np.zeros((cap, obs_dim), np.float32)
        self.terminated = np.zeros(cap, np.float32)
        self.cap, self.size, self.pos = cap, 0, 0

    def add(self, o, a, r, o2, term):
        i = self.pos
        self.obs[i], self.action[i], self.reward[i], self.next_obs[i], self.terminated[i] = (
            o, a, r, o2, term)
        self.pos = (i + 1) % self.cap
        self.size = min(self.size + 1, self.cap)

    def sample(self, n, rng):
        idx = rng.integers(0, self.size, n)
        return {"obs": self.obs[idx], "action": self.action[idx], "reward": self.reward[idx],
                "next_obs": self.next_obs[idx], "terminated": self.terminated[idx]}


def discounted_lqr():
    """Discounted infinite-horizon LQR via the scaled system (sqrt(g) a, sqrt(g) b): minimising
    sum_t g^t (x_t^2 + r u_t^2) is the undiscounted problem for the scaled system, whose Riccati
    solution P gives the optimal cost P x0^2 and the gain K = g b P a / (r + g b^2 P)."""
    sa, sb = math.sqrt(GAMMA) * A_PLANT, math.sqrt(GAMMA) * B_PLANT
    P = scipy_linalg.solve_discrete_are(np.array([[sa]]), np.array([[sb]]), np.eye(1),
                                        R_COST * np.eye(1))[0, 0]
    K = sb * P * sa / (R_COST + sb * P * sb)
    return P, K


def discounted_cost(policy, x0s, horizon=300):
    """Average over x0s of sum_t g^t (x^2 + r u^2) under u = policy(x) (horizon: g^300 ~ 2e-7)."""
    x = np.array(x0s, dtype=np.float64)
    total = np.zeros_like(x)
    for t in range(horizon):
        u = policy(x)
        total += GAMMA ** t * (x * x + R_COST * u * u)
        x = A_PLANT * x + B_PLANT * u
    return float(total.mean())


def test_td3_learns_discounted_lqr():
    torch.manual_seed(0)
    cfg = TD3Config.study().with_overrides({
        "seed": 0, "hidden": (32, 32), "gamma": GAMMA, "batch_size": 64, "actor_lr": 1e-3,
        "critic_lr": 1e-3, "weight_decay": 0.0, "target_update_every": 1,
        "explore_std": 0.3, "explore_std_decay": 5e-4, "explore_std_min": 0.05,
        "smooth_std": 0.1, "smooth_std_decay": 0.0, "learning_starts": 500,
    })
    agent = TD3(1, 1, cfg)
    replay = UniformReplay(20_000, 1, 1)
    rng = np.random.default_rng(0)
    n_steps = 6000
    x = rng.uniform(-1, 1)
    for t in range(n_steps):
        u = float(agent.act(np.array([x]), explore=True)[0])
        x2 = A_PLANT * x + B_PLANT * u
        r = -(x * x + R_COST * u * u)
        # the episode end is a time limit: a truncation, stored with terminated = 0
        replay.add([x], [u], r, [x2], 0.0)
        x = x2
        if (t + 1) % EPISODE == 0:
            x = rng.uniform(-1, 1)
        if replay.size >= cfg.learning_starts:
            agent.update(replay.sample(cfg.batch_size, rng))
        agent.step()

    P, K = discounted_lqr()
    x0s = np.linspace(-1, 1, 21)
    lqr = discounted_cost(lambda x: -K * x, x0s)
    assert lqr == pytest.approx(P * np.mean(x0s ** 2), rel=1e-6)
    learned = discounted_cost(
        lambda x: agent.act(x.reshape(-1, 1), explore=False).reshape(-1), x0s)
    print(f"discounted LQR cost {lqr:.5f}, TD3 cost {learned:.5f} ({learned / lqr - 1:+.2%})")
    assert learned <= 1.10 * lqr


# ---------------------------------------------------------------------------------------------
# (2) gradient clipping per tensor, L2 as Adam weight decay
# ---------------------------------------------------------------------------------------------

def test_per_tensor_clipping_matches_clip_grad_norm_each_tensor():
    g = torch.Generator().manual_seed(1)
    grads = [torch.randn(5, 7, generator=g) * 100, torch.randn(3, generator=g) * 0.01,
             torch.randn(4, 4, generator=g) * 3]
    expected = []
    for t in grads:
        p = torch.nn.Parameter(torch.zeros_like(t))
        p.grad = t.clone()
        torch.nn.utils.clip_grad_norm_(p, 1.0)
        expected.append(p.grad)
    mine = [t.clone() for t in grads]
    clip_grad_per_tensor_(mine, 1.0)
    for a, b, orig in zip(mine, expected, grads):
        torch.testing.assert_close(a, b)
        assert a.norm() <= 1.0 + 1e-6
        if orig.norm() <= 1.0:
            torch.testing.assert_close(a, orig)   # small tensors untouched


def test_update_clips_each_tensor_including_each_critic_slice(monkeypatch):
    """Huge rewards give huge gradients; the gradients handed to Adam have every tensor (each
    critic's own W and b) at norm <= 1 while the raw ones are far above."""
    # the plain update (the spy sits on Adam.step, which the lean one does not call; the lean
    # one equals it bit for bit, tests/test_td3_lean.py)
    agent = TD3(3, 2, TD3Config.study().with_overrides({"batch_size": 16, "update_impl": "plain"}))
    seen = {}

    def spy(opt, name):
        orig = opt.step

        def step(*a, **k):
            seen[name] = [p.grad.clone() for grp in opt.param_groups for p in grp["params"]]
            return orig(*a, **k)
        monkeypatch.setattr(opt, "step", step)

    spy(agent.critic_opt, "critic")
    spy(agent.actor_opt, "actor")
    rng = np.random.default_rng(0)
    batch = {"obs": rng.standard_normal((16, 3)) * 100, "action": rng.uniform(-1, 1, (16, 2)),
             "reward": rng.standard_normal(16) * 1e4, "next_obs": rng.standard_normal((16, 3)),
             "terminated": np.zeros(16)}
    agent.update(batch)
    agent.update(batch)   # second call updates the actor too
    norms = [float(s.norm()) for grad in seen["critic"] for s in grad.unbind(0)]
    assert len(norms) == 2 * 2 * 3      # 2 critics x (W, b) x 3 layers
    assert max(norms) <= 1.0 + 1e-5
    assert sum(n > 0.99 for n in norms) >= 6    # most were clipped (raw norms are huge)
    actor_norms = [float(gr.norm()) for gr in seen["actor"]]
    assert len(actor_norms) == 6 and max(actor_norms) <= 1.0 + 1e-5


def test_weight_decay_is_adam_l2_in_the_gradient():
    cfg = TD3Config.study()
    agent = TD3(2, 1, cfg)
    for opt in (agent.actor_opt, agent.critic_opt):
        assert type(opt) is torch.optim.Adam
        assert not opt.defaults.get("decoupled_weight_decay", False)
        assert all(grp["weight_decay"] == cfg.weight_decay for grp in opt.param_groups)
    # one Adam step by hand: g' = g + lambda w, m = (1-b1) g', v = (1-b2) g'^2,
    # w <- w - lr * (m / (1-b1)) / (sqrt(v / (1-b2)) + eps)  (i.e. w - lr * sign-ish of g')
    w0 = torch.tensor([2.0, -3.0, 0.5])
    g = torch.tensor([0.1, 0.0, -0.2])
    lam, lr, (b1, b2), eps = cfg.weight_decay, 0.01, cfg.adam_betas, cfg.adam_eps
    p = torch.nn.Parameter(w0.clone())
    opt = torch.optim.Adam([p], lr=lr, betas=(b1, b2), eps=eps, weight_decay=lam)
    p.grad = g.clone()
    opt.step()
    gp = g + lam * w0
    m_hat = (1 - b1) * gp / (1 - b1)
    v_hat = (1 - b2) * gp * gp / (1 - b2)
    expected = w0 - lr * m_hat / (v_hat.sqrt() + eps)
    torch.testing.assert_close(p.detach(), expected)
    # AdamW would differ on the zero-gradient element's direction/size
    pw = torch.nn.Parameter(w0.clone())
    optw = torch.optim.AdamW([pw], lr=lr, betas=(b1, b2), eps=eps, weight_decay=lam)
    pw.grad = g.clone()
    optw.step()
    assert not torch.allclose(pw.detach(), expected)


# ---------------------------------------------------------------------------------------------
# (3) schedules
# ---------------------------------------------------------------------------------------------

def _random_batch(rng, n, obs_dim, act_dim):
    return {"obs": rng.standard_normal((n, obs_dim)), "action": rng.uniform(-1, 1, (n, act_dim)),
            "reward": rng.standard_normal(n), "next_obs": rng.standard_normal((n, obs_dim)),
            "terminated": (rng.random(n) < 0.1).astype(np.float64)}


def test_noise_std_schedules():
    agent = TD3(2, 1, TD3Config.study())
    for n in range(1, 40_001):
        agent.step()
        if n in (1, 10, 1000, 19_000, 40_000):
            assert agent.explore_std == pytest.approx(max(0.05 * (1 - 2e-4) ** n, 0.001),
                                                      rel=1e-9)
            assert agent.smooth_std == pytest.approx(0.1 * (1 - 1e-4) ** n, rel=1e-9)
    assert agent.explore_std == 0.001   # floor reached (0.05 (1-2e-4)^n = 0.001 at n ~ 19560)


def test_exploration_noise_std_and_clipping():
    agent = TD3(2, 1, TD3Config.study().with_overrides({"explore_std": 0.3,
                                                         "explore_std_decay": 0.0}))
    obs = np.zeros((20_000, 2))
    det = agent.act(obs, explore=False)
    noisy = agent.act(obs, explore=True)
    assert np.all(np.abs(noisy) <= 1.0)
    assert np.std(noisy - det) == pytest.approx(0.3, rel=0.03)


def test_target_update_every_10_agent_steps_and_policy_delay_2():
    agent = TD3(3, 2, TD3Config.study().with_overrides({"batch_size": 8}))
    rng = np.random.default_rng(0)
    target_steps, actor_flags = [], []
    for t in range(1, 61):
        before = [p.clone() for p in agent.actor_target.parameters()]
        info = agent.update(_random_batch(rng, 8, 3, 2))
        actor_flags.append(info["actor_updated"])
        updated = agent.step()
        after = agent.actor_target.parameters()
        changed = any(not torch.equal(a, b) for a, b in zip(before, after))
        assert updated == changed
        if updated:
            target_steps.append(t)
    assert target_steps == list(range(10, 61, 10))
    assert actor_flags == [t % 2 == 0 for t in range(1, 61)]
    assert (agent.critic_updates, agent.actor_updates, agent.target_updates) == (60, 30, 6)
    # soft update is tau-lerp of every target parameter
    tgt = [p.clone() for p in agent.critic_target.parameters()]
    agent.soft_update()
    for old, new, online in zip(tgt, agent.critic_target.parameters(), agent.critic.parameters()):
        torch.testing.assert_close(new, old + 0.005 * (online - old))


def test_authors_preset_updates_targets_with_policy():
    cfg = TD3Config.authors().with_overrides({"hidden": (16, 16), "batch_size": 8})
    assert (cfg.actor_lr, cfg.critic_lr, cfg.gamma, cfg.batch_size, cfg.weight_decay,
            cfg.grad_clip, cfg.explore_std, cfg.smooth_std, cfg.smooth_clip, cfg.policy_delay,
            cfg.tau) == (3e-4, 3e-4, 0.99, 8, 0.0, None, 0.1, 0.2, 0.5, 2, 0.005)
    agent = TD3(3, 2, cfg)
    rng = np.random.default_rng(0)
    for _ in range(6):
        agent.update(_random_batch(rng, 8, 3, 2))
        assert not agent.step()
    assert agent.target_updates == agent.actor_updates == 3
    assert agent.explore_std == 0.1 and agent.smooth_std == 0.2


def test_termination_stops_bootstrap_truncation_does_not():
    """With the critic target fixed, the TD target is r for terminated and r + g min Q' else:
    checked through the returned |delta| at a zero-learning-rate agent."""
    cfg = TD3Config.study().with_overrides({"actor_lr": 1e-12, "critic_lr": 1e-12,
                                            "smooth_std": 0.0, "batch_size": 4})
    agent = TD3(2, 1, cfg)
    rng = np.random.default_rng(3)
    b = _random_batch(rng, 4, 2, 1)
    b["terminated"] = np.array([1.0, 0.0, 1.0, 0.0])
    with torch.no_grad():
        o = torch.as_tensor(b["obs"], dtype=torch.float32)
        a = torch.as_tensor(b["action"], dtype=torch.float32)
        o2 = torch.as_tensor(b["next_obs"], dtype=torch.float32)
        q = agent.critic(o, a)
        qn = agent.critic_target(o2, agent.actor_target(o2).clamp(-1, 1)).amin(0)
        y = torch.as_tensor(b["reward"], dtype=torch.float32) + cfg.gamma * (
            1 - torch.as_tensor(b["terminated"], dtype=torch.float32)) * qn
        expected = (q - y).abs().amax(0).numpy()
    info = agent.update(b)
    np.testing.assert_allclose(info["td_abs"], expected, rtol=1e-5, atol=1e-6)
    # is_weights scale the loss per sample
    agent2 = TD3(2, 1, cfg)
    w = np.array([1.0, 0.5, 0.0, 2.0])
    info2 = agent2.update(b, is_weights=w)
    d2 = ((q - y) ** 2).numpy()
    assert info2["critic_loss"] == pytest.approx(float(0.5 * (d2 * w).mean(1).sum()), rel=1e-5)


def test_target_q_mean_and_n_step_targets():
    """target_q = "mean" (the diagnostic of docs/training.md): y = r + g (Q1' + Q2')/2, written
    out here from the two target critics, and differs from TD3's min; n_step = 5 bootstraps
    with g^5."""
    cfg = TD3Config.study().with_overrides({"actor_lr": 1e-12, "critic_lr": 1e-12, "smooth_std": 0.0,
                                            "batch_size": 4, "target_q": "mean"})
    agent = TD3(2, 1, cfg)
    b = _random_batch(np.random.default_rng(4), 4, 2, 1)
    b["terminated"] = np.zeros(4)
    with torch.no_grad():
        o = torch.as_tensor(b["obs"], dtype=torch.float32)
        o2 = torch.as_tensor(b["next_obs"], dtype=torch.float32)
        q = agent.critic(o, torch.as_tensor(b["action"], dtype=torch.float32))
        both = agent.critic_target(o2, agent.actor_target(o2).clamp(-1, 1))
        r = torch.as_tensor(b["reward"], dtype=torch.float32)
        y_mean = r + cfg.gamma * 0.5 * (both[0] + both[1])
        y_min = r + cfg.gamma * torch.minimum(both[0], both[1])
    assert float((y_mean - y_min).abs().max()) > 1e-4
    info = agent.update(b)
    np.testing.assert_allclose(info["td_abs"], (q - y_mean).abs().amax(0).numpy(), rtol=1e-5, atol=1e-6)
    # n_step = 5: the stored reward is already the 5-step sum, the bootstrap is discounted by gamma^5
    agent5 = TD3(2, 1, cfg.with_overrides({"n_step": 5, "target_q": "min"}))
    with torch.no_grad():
        q5 = agent5.critic(o, torch.as_tensor(b["action"], dtype=torch.float32))
        both5 = agent5.critic_target(o2, agent5.actor_target(o2).clamp(-1, 1))
        y5 = r + cfg.gamma ** 5 * torch.minimum(both5[0], both5[1])
    info5 = agent5.update(b)
    np.testing.assert_allclose(info5["td_abs"], (q5 - y5).abs().amax(0).numpy(), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="target_q"):
        TD3Config.study().with_overrides({"target_q": "max"})


# ---------------------------------------------------------------------------------------------
# networks and config
# ---------------------------------------------------------------------------------------------

def test_networks_init_float32_glorot_zero_bias():
    agent = TD3(6, 2, TD3Config.study())
    lins = [m for m in agent.actor if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lins] == [(6, 64), (64, 32), (32, 2)]
    for m in lins:
        bound = math.sqrt(6 / (m.in_features + m.out_features))
        assert m.weight.dtype == torch.float32
        wmax = float(m.weight.detach().abs().max())
        assert 0.8 * bound < wmax <= bound
        assert torch.all(m.bias == 0)
    assert isinstance(agent.actor[-1], torch.nn.Tanh)
    for w, b in zip(agent.critic.weights, agent.critic.biases):
        bound = math.sqrt(6 / (w.shape[1] + w.shape[2]))
        assert w.dtype == torch.float32 and float(w.detach().abs().max()) <= bound
        assert not torch.equal(w[0], w[1])           # two independent critics
        assert torch.all(b == 0)
    q = agent.critic(torch.zeros(5, 6), torch.zeros(5, 2))
    assert q.shape == (2, 5)
    torch.testing.assert_close(agent.critic.q1(torch.ones(5, 6), torch.ones(5, 2)),
                               agent.critic(torch.ones(5, 6), torch.ones(5, 2))[0])
    # same seed, same networks; other seed, other networks
    assert torch.equal(TD3(6, 2).actor[0].weight, agent.actor[0].weight)
    assert not torch.equal(TD3(6, 2, TD3Config(seed=1)).actor[0].weight, agent.actor[0].weight)


def test_actor_hidden_sizes_the_actor_alone():
    """TD3Config.actor_hidden: () gives a linear actor tanh(W o + b), the critics keep ``hidden``;
    a checkpoint of one actor size does not load into another."""
    from torch import nn
    linear = TD3(6, 2, TD3Config(actor_hidden=()))
    assert [type(m) for m in linear.actor] == [nn.Linear, nn.Tanh]
    assert linear.actor[0].weight.shape == (2, 6)
    assert [w.shape[1:] for w in linear.critic.weights] == [(8, 64), (64, 32), (32, 1)]
    obs = torch.randn(4, 6)
    torch.testing.assert_close(linear.actor(obs), torch.tanh(obs @ linear.actor[0].weight.T))
    assert TD3Config().actor_hidden is None and len(TD3(6, 2).actor) == 6
    with pytest.raises(ValueError, match="actor_hidden"):
        TD3Config(actor_hidden=(0,))
    with pytest.raises(ValueError, match="actor_hidden"):
        TD3(6, 2).load_state_dict(linear.state_dict())


def test_config_overrides_and_presets():
    cfg = TD3Config.study()
    assert (cfg.actor_lr, cfg.critic_lr, cfg.grad_clip, cfg.weight_decay, cfg.gamma,
            cfg.buffer_size, cfg.batch_size, cfg.tau, cfg.target_update_every, cfg.policy_delay,
            cfg.explore_std, cfg.explore_std_decay, cfg.explore_std_min, cfg.smooth_std,
            cfg.smooth_std_decay, cfg.smooth_clip, cfg.hidden, cfg.seed) == (
        1e-3, 1e-4, 1.0, 1e-3, 0.995, 1_000_000, 512, 0.005, 10, 2, 0.05, 2e-4, 0.001, 0.1,
        1e-4, 0.5, (64, 32), 0)
    c2 = cfg.with_overrides({"gamma": 0.99, "hidden": [128, 64]})
    assert c2.gamma == 0.99 and c2.hidden == (128, 64) and cfg.gamma == 0.995
    with pytest.raises(ValueError, match=r"'gama'.*gamma"):
        cfg.with_overrides({"gama": 0.9})
    with pytest.raises(ValueError, match="tau"):
        cfg.with_overrides({"tau": 0.0})
    with pytest.raises(ValueError, match="target_update_on"):
        cfg.with_overrides({"target_update_on": "sometimes"})
    assert TD3Config.preset("authors") == TD3Config.authors()


# ---------------------------------------------------------------------------------------------
# (4) exact resume
# ---------------------------------------------------------------------------------------------

def _train(agent, rng, n):
    for _ in range(n):
        agent.act(rng.standard_normal(3), explore=True)
        agent.update(_random_batch(rng, 16, 3, 2), is_weights=rng.uniform(0.2, 1.0, 16))
        agent.step()


def test_state_dict_exact_resume():
    cfg = TD3Config.study().with_overrides({"batch_size": 16, "seed": 7})
    ref = TD3(3, 2, cfg)
    rng_ref = np.random.default_rng(11)
    _train(ref, rng_ref, 25)
    _train(ref, rng_ref, 25)

    first = TD3(3, 2, cfg)
    rng = np.random.default_rng(11)
    _train(first, rng, 25)
    buf = io.BytesIO()
    torch.save(first.state_dict(), buf)
    buf.seek(0)
    fresh = TD3(3, 2, cfg.with_overrides({"seed": 123}))   # different seed: all comes from state
    fresh.load_state_dict(torch.load(buf, weights_only=False))
    del first
    _train(fresh, rng, 25)

    for m_ref, m_new in ((ref.actor, fresh.actor), (ref.critic, fresh.critic),
                         (ref.actor_target, fresh.actor_target),
                         (ref.critic_target, fresh.critic_target)):
        for a, b in zip(m_ref.state_dict().values(), m_new.state_dict().values()):
            assert torch.equal(a, b)
    assert (ref.explore_std, ref.smooth_std, ref.agent_steps, ref.critic_updates,
            ref.actor_updates, ref.target_updates) == (
        fresh.explore_std, fresh.smooth_std, fresh.agent_steps, fresh.critic_updates,
        fresh.actor_updates, fresh.target_updates)
    x = np.ones(3)
    np.testing.assert_array_equal(ref.act(x, explore=True), fresh.act(x, explore=True))


def test_bc_regulariser_pulls_the_actor_to_the_replayed_actions():
    """With bc_alpha tiny the actor loss is the behaviour-cloning term alone: actor updates make
    pi(s) approach the batch's actions (here a fixed linear map of s)."""
    cfg = TD3Config.study().with_overrides({"hidden": (16, 16), "bc_alpha": 1e-9, "policy_delay": 1,
                                            "batch_size": 64, "grad_clip": None, "weight_decay": 0.0})
    agent = TD3(3, 2, cfg)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((64, 3))
    act = np.tanh(obs @ np.array([[0.5, -0.2], [0.1, 0.3], [-0.4, 0.2]]))
    batch = {"obs": obs, "action": act, "reward": np.zeros(64), "next_obs": obs, "terminated": np.zeros(64)}

    def mse():
        return float(np.mean((agent.act(obs, explore=False) - act) ** 2))

    before = mse()
    for _ in range(300):
        agent.update(batch)
    assert mse() < 0.1 * before


def test_advantage_critic_is_local_quadratic_and_the_actor_follows_its_slope():
    """critic_form="advantage": Q = V + g.(a - mu) - 1/2 sum softplus(h) (a - mu)^2 from the
    network's raw outputs, by hand; the actor's gradient is g(s) . dpi/dtheta (mu detached)."""
    cfg = TD3Config.study().with_overrides({"seed": 3, "critic_form": "advantage", "hidden": (8, 4)})
    agent = TD3(5, 2, cfg)
    gen = torch.Generator().manual_seed(1)
    obs, act, mu = (torch.randn(7, n, generator=gen) for n in (5, 2, 2))
    critic = agent.critic
    x = obs
    for i, (w, b) in enumerate(zip(critic.weights, critic.biases)):
        x = x @ w[0] + b[0]
        if i < len(critic.weights) - 1:
            x = torch.relu(x)
    v, g, h = x[:, 0], x[:, 1:3], torch.log1p(torch.exp(x[:, 3:5]))
    expected = v + (g * (act - mu)).sum(1) - 0.5 * (h * (act - mu) ** 2).sum(1)
    torch.testing.assert_close(critic.q1(obs, act, mu), expected)
    torch.testing.assert_close(critic(obs, act, mu)[0], expected)
    with pytest.raises(ValueError, match="mu"):
        critic.q1(obs, act)

    pi = agent.actor(obs)
    (-critic.q1(obs, pi, pi.detach()).mean()).backward(inputs=list(agent.actor.parameters()))
    got = [p.grad.clone() for p in agent.actor.parameters()]
    agent.actor.zero_grad(set_to_none=True)
    pi = agent.actor(obs)
    (-(g.detach() * pi).sum(1).mean()).backward()
    for a, b in zip(got, (p.grad for p in agent.actor.parameters())):
        torch.testing.assert_close(a, b)
    with pytest.raises(ValueError, match="critic_form"):
        TD3Config.study().with_overrides({"critic_form": "dueling"})
