"""TD3, Twin Delayed Deep Deterministic policy gradient (Fujimoto, van Hoof, Meger 2018).

Written in the style of CleanRL's ``td3_continuous_action.py``: the networks, then one
configuration dataclass holding every hyperparameter, then the agent whose :meth:`TD3.update`
reads top to bottom as the algorithm. The agent holds no replay buffer and no environment; the
training loop (the DRL issue's trainer) owns both and drives the agent like this::

    agent = TD3(obs_dim, act_dim, TD3Config.study().with_overrides(diagram["training"]))
    for each agent step (one sample time of the agent block):
        a = agent.act(obs, explore=True)                # Gaussian exploration, clipped to [-1, 1]
        ... advance the plant, observe r, obs', terminated, truncated
        buffer.add(obs, a, r, obs', terminated)         # NOT terminated or truncated (see below)
        if buffer.size >= cfg.learning_starts:
            for _ in range(cfg.updates_per_step):
                idx, w, batch = buffer.sample(cfg.batch_size, beta, rng)
                info = agent.update(batch, is_weights=w)
                buffer.update_priorities(idx, info["td_abs"])
        agent.step()                                    # ONE agent step: noise decay, target update

Agent-step semantics (explicit, because the study's tool counts in agent steps)
------------------------------------------------------------------------------
* :meth:`TD3.step` is called once per agent step (environment transition), after that step's
  updates. It increments ``agent_steps``, multiplies both noise standard deviations by their
  decay factors (floored at their minima) and, with ``target_update_on == "agent_steps"``,
  soft-updates all target networks when ``agent_steps % target_update_every == 0`` and at least
  one critic update has happened (before learning starts the targets equal the online networks,
  so the update would only add rounding). Hence after ``n`` calls
  ``explore_std == max(explore_std0 * (1 - explore_std_decay)**n, explore_std_min)`` (the same
  for the smoothing std), and target updates happen at agent steps 10, 20, 30, ...
* :meth:`TD3.update` is one critic update (both critics), plus an actor update on every
  ``policy_delay``-th critic update (critic updates 2, 4, 6, ... as in the authors' code,
  ``total_it % policy_freq == 0`` after the increment). The policy delay and the target-update
  period are independent counters (the study: delay 2 in critic updates, target period 10 in
  agent steps). With ``target_update_on == "policy_update"`` (the authors' code) the targets
  are instead soft-updated right after each actor update and ``target_update_every`` is unused.

Update equations (one call of :meth:`TD3.update`, batch of size M)
-----------------------------------------------------------------
* target action ``a' = clip(pi_targ(s') + clip(eps, -c, c), -1, 1)``, ``eps ~ N(0, smooth_std^2)``
  (target policy smoothing, TD3 paper sec. 5.3);
* ``y = r + gamma * (1 - terminated) * min(Q1_targ(s', a'), Q2_targ(s', a'))`` (clipped double
  Q). Only a true termination stops the bootstrap: the end of an episode by its time limit (the
  study's 10 s) is a truncation and is stored with ``terminated = 0``, so it bootstraps;
* ``delta_k = Q_k(s, a) - y`` and the critic loss, per critic,
  ``L_k = 1/(2M) * sum_i w_i * delta_k,i^2`` (MathWorks' rlTD3Agent loss, with the importance
  sampling weights ``w_i`` of prioritized replay when given, else ``w_i = 1``); the two losses
  are summed (the critics share no parameter, so this is the same as two separate steps);
* the priority returned for prioritized replay is ``max(|delta_1|, |delta_2|)`` per sample
  (the study; same as :func:`controllers.learning.replay.twin_td_abs`);
* every ``policy_delay``-th update: actor loss ``-1/M * sum_i Q1(s_i, pi(s_i))`` (the paper and
  MathWorks: the first critic), gradient w.r.t. the actor parameters only;
* gradients: each parameter tensor's gradient is clipped separately to l2 norm
  ``grad_clip`` (MathWorks' ``GradientThreshold = 1`` with the default
  ``GradientThresholdMethod = "l2norm"``, which acts per learnable parameter), i.e. the
  per-tensor equivalent of ``torch.nn.utils.clip_grad_norm_(p, 1.0)`` for each ``p``; then
  ``torch.optim.Adam(weight_decay=...)``: the L2 factor enters as ``+ lambda * w`` in the
  gradient, i.e. classic L2 regularisation (MathWorks' ``L2RegularizationFactor``), NOT AdamW's
  decoupled decay. The L2 term is added after clipping (inside Adam's step);
* soft target update ``theta_targ <- (1 - tau) theta_targ + tau theta`` for the target actor and
  both target critics (``torch._foreach_lerp_``).

The twin critics are evaluated in one fused forward: their weights are stacked as
``(2, fan_in, fan_out)`` tensors and each layer is one ``torch.baddbmm``. Per-tensor clipping
still acts on each critic's own weight matrix (the slices ``W[0]`` and ``W[1]``), so the
semantics are exactly those of two separate critic networks.

Measured cost of one :meth:`TD3.update` (study preset, batch 512, hidden (64, 32), obs_dim 8,
act_dim 2, float32, CPU, torch 2.13 CPU build, 1 intra-op thread, IS weights given; median over
300 updates, half of them with the actor update): 2.6 to 3.2 ms on the development machine's
2-core container across repeated runs (2 threads: same). ``python -m controllers.learning.td3``
reproduces the measurement. (A figure of about 4.5 ms for plain eager PyTorch was given as the
starting point; it was not measured here on the same machine, so it is no like-for-like comparison.) Adam dominates (~25 %, the
per-tensor update of 18 tensors). ``fused=True`` Adam (the same update rule in one kernel per
step) measured 2.60 against 2.97–3.33 ms side by side in one process, so it is used on CPU.

The update written below is the reference (``update_impl: plain``). By default (``auto``) the
same update runs as :class:`controllers.learning.td3_lean.LeanUpdate`: the same tensor
operations without autograd and without ``Adam.step``'s Python, equal bit for bit and
1.5-1.7x faster at the trainer's sizes (``benchmarks/bench_update.py``, docs/training.md "The
update's speed").
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import torch
from torch import nn

# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------

_TARGET_UPDATE_MODES = ("agent_steps", "policy_update")
CRITIC_FORMS = ("plain", "advantage")
TARGET_Q_FORMS = ("min", "mean")
UPDATE_IMPLS = ("auto", "plain", "lean")



def value_problem(annotation: str, value: object) -> str | None:
    """What is wrong with ``value`` for a TD3Config field annotated ``annotation`` (None: nothing):
    the field's type, numbers finite (the ranges are TD3Config's own checks). A list stands for a
    tuple (YAML has no tuples)."""
    kinds = [k.strip() for k in annotation.split("|")]
    if value is None:
        return None if "None" in kinds else "a value (not null)"
    base = kinds[0]

    def number(v: object, integer: bool) -> bool:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return False
        return isinstance(v, int) if integer else math.isfinite(v)

    if base in ("int", "float"):
        return None if number(value, base == "int") else ("an integer" if base == "int" else "a finite number")
    if base in ("bool", "str"):
        return None if isinstance(value, bool if base == "bool" else str) else \
            ("true or false" if base == "bool" else "a word")
    if base.startswith("tuple["):
        inner = [k.strip() for k in base[len("tuple["):-1].split(",")]
        integer = inner[0] == "int"
        what = f"a list of {'integers' if integer else 'finite numbers'}"
        if not isinstance(value, (tuple, list)) or not all(number(v, integer) for v in value):
            return what
        if "..." not in inner and len(value) != len(inner):
            return f"{what} of length {len(inner)}"
    return None


@dataclass(frozen=True)
class TD3Config:
    """Every TD3 hyperparameter. Defaults = the study's values (:meth:`study`).

    The study's values are those of the tool it used and match MathWorks' ``rlTD3Agent``
    example one for one; docs/training.md lists them and fixes their semantics. A diagram's
    ``training:`` section and the CLI override fields through :meth:`with_overrides`.
    """

    # -- reproducibility ---------------------------------------------------------------------
    seed: int = 0
    """Seeds network initialisation and both noise generators (the study used ``rng(0)``)."""

    # -- networks ----------------------------------------------------------------------------
    hidden: tuple[int, ...] = (64, 32)
    """Hidden layer widths of the actor and of each critic (ReLU). (64, 32): the study's
    networks. The actor ends in tanh (actions in [-1, 1]); each critic takes concat(s, a) and
    ends in one linear output. Weights Glorot-uniform, biases zero (issue; MathWorks' default
    initialisation of fully connected layers)."""

    actor_hidden: tuple[int, ...] | None = None
    """Hidden layer widths of the actor alone; None: :attr:`hidden` (the study's, one size for
    both). ``()`` makes the actor linear, a = tanh(W o + b): the warm start's policy class
    (``training.init_linear``) with nothing else for the actor update to move (docs/training.md,
    "A linear actor")."""

    critic_form: str = "plain"
    """"plain": each critic is an MLP of concat(s, a) (the study's and the authors' critics).
    "advantage": each critic is an MLP of s alone whose 1 + 2m outputs are V(s), g(s) and h(s),
    and Q(s, a) = V(s) + g(s)·(a - mu(s)) - 1/2 sum_j softplus(h_j(s)) (a_j - mu_j(s))^2 with mu
    the actor (for the target critics the target actor), held constant (detached): the action
    enters only through its deviation from the policy, which the state cannot explain, and the
    actor's gradient is g(s)·dpi/dtheta (a local, NAF-like advantage; the compatible form of the
    deterministic policy gradient, Silver et al. 2014). docs/training.md says what it gave."""

    # -- optimisation ------------------------------------------------------------------------
    actor_lr: float = 1e-3
    """Adam learning rate of the actor (study: 1e-3)."""
    critic_lr: float = 1e-4
    """Adam learning rate of the critics (study: 1e-4)."""
    grad_clip: float | None = 1.0
    """Gradient threshold: each parameter tensor's gradient is clipped to this l2 norm
    separately (study: 1, MathWorks' GradientThreshold with the l2norm method). None: off."""
    weight_decay: float = 1e-3
    """L2 factor, given to ``torch.optim.Adam(weight_decay=...)`` (L2 in the gradient, not
    AdamW) for actor and critics (study: MathWorks' L2RegularizationFactor 1e-3)."""
    decay_biases: bool = True
    """Whether the L2 factor also applies to bias vectors (by default Adam's weight
    decay applies to all parameters; MathWorks' layers default to BiasL2Factor = 0, i.e. False)."""
    adam_betas: tuple[float, float] = (0.9, 0.999)
    """Adam's (beta1, beta2): torch's and MathWorks' defaults."""
    adam_eps: float = 1e-8
    """Adam's epsilon: torch's and MathWorks' default."""

    # -- TD targets --------------------------------------------------------------------------
    gamma: float = 0.995
    """Discount factor (study: 0.995)."""
    tau: float = 0.005
    """Soft target update factor (study: 0.005)."""
    target_update_every: int = 10
    """Soft-update the targets every this many AGENT steps (study: 10, MathWorks'
    TargetUpdateFrequency), counted by :meth:`TD3.step`, independent of ``policy_delay``."""
    target_update_on: str = "agent_steps"
    """"agent_steps" (the study: every ``target_update_every`` agent steps) or
    "policy_update" (the authors' code: right after each delayed actor update)."""
    target_q: str = "min"
    """"min": the TD target bootstraps from min(Q1_targ, Q2_targ), TD3's clipped double Q (study,
    authors). "mean": from their mean, a diagnostic that removes the clipped double Q's
    underestimation (docs/training.md, "Why the fine-tuning failed", point 2); not TD3."""
    policy_delay: int = 2
    """The actor (and, for "policy_update", the targets) update every this many critic updates
    (study and authors: 2)."""
    smooth_std: float = 0.1
    """Initial std of the target-policy smoothing noise (study: 0.1)."""
    smooth_std_decay: float = 1e-4
    """Smoothing std multiplied by (1 - this) at each agent step (study: 1e-4)."""
    smooth_std_min: float = 0.0
    """Floor of the smoothing std (the study gives none; 0 = no floor)."""
    smooth_clip: float = 0.5
    """Smoothing noise clipped to [-smooth_clip, smooth_clip] (study: 0.5)."""

    # -- exploration -------------------------------------------------------------------------
    explore_std: float = 0.05
    """Initial std of the Gaussian exploration noise, actions in [-1, 1] (study: 0.05)."""
    explore_std_decay: float = 2e-4
    """Exploration std multiplied by (1 - this) at each agent step (study: 2e-4)."""
    explore_std_min: float = 0.001
    """Floor of the exploration std (study: 0.001)."""
    explore_correlation: float = 0.0
    """Correlation rho of the exploration noise from one agent step to the next (0: white, the
    study's). With rho > 0 the trainer draws n_k = rho n_(k-1) + sqrt(1 - rho^2) xi_k, xi_k ~
    N(0, 1), times the step's std (an AR(1), Ornstein-Uhlenbeck-like noise with the same
    per-step std and a correlation time of -1/ln(rho) steps), restarted at each episode."""

    # -- replay and schedule (used by the training loop) -------------------------------------
    buffer_size: int = 1_000_000
    """Replay capacity in transitions (study: 1e6)."""
    batch_size: int = 512
    """Mini-batch size (study: 512)."""
    learning_starts: int = 512
    """Updates begin once the buffer holds this many transitions (study: one mini-batch,
    MathWorks' behaviour of learning as soon as a mini-batch is available)."""
    updates_per_step: int = 1
    """Calls of :meth:`TD3.update` per agent step once learning has started (study: 1)."""
    bc_alpha: float | None = None
    """TD3+BC's regulariser (Fujimoto and Gu 2021), off in both presets: when set, the actor
    loss is -lambda * mean Q1(s, pi(s)) + mean (pi(s) - a)^2 (mean over batch and actions) with
    lambda = bc_alpha / mean |Q1(s, pi(s))| (a the replayed actions). It keeps a warm-started
    actor near the actions its data came from while the critic's action-gradient is still poor
    (the paper's value 2.5 is for actions spread over [-1, 1]; a near-deterministic buffer's
    (pi - a)^2 is ~ noise std^2, so the balance needs a far smaller value)."""
    actor_starts: int = 0
    """Critic updates before the first actor update (study: 0). With an actor initialised to a
    known controller (``training.init_linear``) a fresh critic's first gradients would undo it;
    this lets the critic learn that controller's values first."""

    n_step: int = 1
    """Rewards summed per stored transition (1: the study's one-step TD). With n > 1 the trainer
    stores (s_k, a_k, sum_{j<n} gamma^j r_{k+1+j}, s_{k+n}) and the target bootstraps with
    gamma^n: the action's effect on the next n rewards enters the target as measured rather
    than through the critic's own slope at s_{k+1} (docs/training.md, "n-step returns")."""

    device: str = "cpu"
    """torch device of the networks."""

    update_impl: str = "auto"
    """How :meth:`TD3.update` computes the (same) update: "plain", torch autograd and
    ``torch.optim.Adam.step``, the reference; "lean", the same tensor operations written out
    without autograd and Adam's fused kernel called directly (controllers/learning/td3_lean.py),
    equal to "plain" bit for bit and 1.5-1.7x faster at the trainer's sizes (docs/training.md,
    "The update's speed"); it needs ``critic_form: plain`` and ``device: cpu``. "auto" (default):
    "lean" where it is supported, else "plain". Not a hyperparameter: every setting gives the
    same numbers."""

    actor_out_scale: float = 1.0
    """Factor on the actor's last layer weights at initialisation (1: plain Glorot). A small
    value (the scratch preset's 0.1) starts the policy near a = 0, away from tanh's saturation
    (docs/training.md, "Training settings that fit the plant")."""

    def __post_init__(self) -> None:
        hidden = tuple(int(h) for h in self.hidden)
        object.__setattr__(self, "hidden", hidden)
        object.__setattr__(self, "adam_betas", tuple(float(b) for b in self.adam_betas))
        if not hidden or any(h <= 0 for h in hidden):
            raise ValueError(f"hidden must be non-empty positive widths, got {self.hidden}")
        if self.actor_hidden is not None:
            actor_hidden = tuple(int(h) for h in self.actor_hidden)
            object.__setattr__(self, "actor_hidden", actor_hidden)
            if any(h <= 0 for h in actor_hidden):
                raise ValueError(f"actor_hidden must be positive widths, got {self.actor_hidden}")
        checks = {
            "actor_lr": self.actor_lr > 0, "critic_lr": self.critic_lr > 0,
            "grad_clip": self.grad_clip is None or self.grad_clip > 0,
            "weight_decay": self.weight_decay >= 0, "gamma": 0 <= self.gamma <= 1,
            "tau": 0 < self.tau <= 1, "target_update_every": self.target_update_every >= 1,
            "policy_delay": self.policy_delay >= 1, "smooth_std": self.smooth_std >= 0,
            "smooth_std_decay": 0 <= self.smooth_std_decay < 1,
            "smooth_std_min": self.smooth_std_min >= 0, "smooth_clip": self.smooth_clip >= 0,
            "explore_std": self.explore_std >= 0,
            "explore_std_decay": 0 <= self.explore_std_decay < 1,
            "explore_std_min": self.explore_std_min >= 0, "buffer_size": self.buffer_size >= 1,
            "batch_size": self.batch_size >= 1, "learning_starts": self.learning_starts >= 0,
            "updates_per_step": self.updates_per_step >= 0, "actor_starts": self.actor_starts >= 0,
            "bc_alpha": self.bc_alpha is None or self.bc_alpha > 0, "n_step": self.n_step >= 1,
            "explore_correlation": 0.0 <= self.explore_correlation < 1.0,
            "actor_out_scale": self.actor_out_scale > 0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError("invalid TD3Config value(s): "
                             + ", ".join(f"{k}={getattr(self, k)!r}" for k in bad))
        if self.critic_form not in CRITIC_FORMS:
            raise ValueError(f"critic_form must be one of {CRITIC_FORMS}, got {self.critic_form!r}")
        if self.target_q not in TARGET_Q_FORMS:
            raise ValueError(f"target_q must be one of {TARGET_Q_FORMS}, got {self.target_q!r}")
        if self.update_impl not in UPDATE_IMPLS:
            raise ValueError(f"update_impl must be one of {UPDATE_IMPLS}, got {self.update_impl!r}")
        if self.update_impl == "lean" and not self.lean_update_supported():
            raise ValueError("update_impl 'lean' supports critic_form 'plain' on device 'cpu' only "
                             "(with a torch that has torch._fused_adam_), "
                             f"got critic_form {self.critic_form!r}, device {self.device!r}; "
                             "use update_impl 'plain'")
        if self.target_update_on not in _TARGET_UPDATE_MODES:
            raise ValueError(f"target_update_on must be one of {_TARGET_UPDATE_MODES}, "
                             f"got {self.target_update_on!r}")

    def lean_update_supported(self) -> bool:
        """Whether ``update_impl: lean`` can run this configuration (plain critics, CPU, and a
        torch with the fused Adam kernel that ``Adam(fused=True)`` on the CPU uses)."""
        return self.critic_form == "plain" and self.device == "cpu" and hasattr(torch, "_fused_adam_")

    @classmethod
    def study(cls) -> "TD3Config":
        """The study's hyperparameters (= the defaults; MathWorks rlTD3Agent example values)."""
        return cls()

    @classmethod
    def authors(cls) -> "TD3Config":
        """The TD3 authors' defaults (Fujimoto et al. 2018 and their reference code):
        Adam 3e-4 for actor and critics, no weight decay, no gradient clipping, gamma 0.99,
        batch 256, tau 0.005 applied with each delayed policy update (policy delay 2),
        exploration std 0.1 constant, smoothing std 0.2 constant clipped at 0.5, hidden
        (256, 256), 25e3 start steps (their start steps act uniformly at random; here it is
        only the point where updates begin), 1e6 buffer."""
        return cls(
            hidden=(256, 256), actor_lr=3e-4, critic_lr=3e-4, grad_clip=None, weight_decay=0.0,
            gamma=0.99, tau=0.005, target_update_every=1, target_update_on="policy_update",
            policy_delay=2, smooth_std=0.2, smooth_std_decay=0.0, smooth_std_min=0.0,
            smooth_clip=0.5, explore_std=0.1, explore_std_decay=0.0, explore_std_min=0.0,
            buffer_size=1_000_000, batch_size=256, learning_starts=25_000, updates_per_step=1,
        )

    @classmethod
    def preset(cls, name: str) -> "TD3Config":
        """``"study"`` or ``"authors"``."""
        presets = {"study": cls.study, "authors": cls.authors}
        if name not in presets:
            raise ValueError(f"unknown TD3 preset {name!r}; choose from {sorted(presets)}")
        return presets[name]()

    def with_overrides(self, overrides: Mapping[str, Any] | None) -> "TD3Config":
        """A copy with the given fields replaced (a diagram's ``training:`` section, CLI
        ``key=value`` pairs). An unknown key raises ValueError naming it and close matches."""
        if not overrides:
            return self
        fields = {f.name: f for f in dataclasses.fields(self)}
        for key, value in overrides.items():
            if key not in fields:
                close = difflib.get_close_matches(str(key), list(fields), n=3, cutoff=0.5)
                hint = f"; did you mean {', '.join(close)}?" if close else ""
                raise ValueError(f"unknown TD3 hyperparameter {key!r}{hint}")
            problem = value_problem(str(fields[key].type), value)
            if problem:
                raise ValueError(f"TD3 hyperparameter {key} expects {problem}, got {str(value)[:200]!r}")
        return dataclasses.replace(self, **dict(overrides))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------------------------
# Networks
# ---------------------------------------------------------------------------------------------

def _glorot_(weight: torch.Tensor, fan_in: int, fan_out: int, gen: torch.Generator) -> None:
    bound = math.sqrt(6.0 / (fan_in + fan_out))
    with torch.no_grad():
        weight.uniform_(-bound, bound, generator=gen)


def make_actor(obs_dim: int, act_dim: int, hidden: tuple[int, ...],
               gen: torch.Generator, out_scale: float = 1.0) -> nn.Sequential:
    """Actor MLP ``obs -> [Linear, ReLU]* -> Linear -> Tanh`` (actions in [-1, 1]), Glorot-uniform
    weights (the last layer's times ``out_scale``) and zero biases. An ``nn.Sequential``, so
    :func:`controllers.learning.torch_policy.from_torch` exports it as-is."""
    sizes = (obs_dim, *hidden, act_dim)
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        lin = nn.Linear(n_in, n_out)
        _glorot_(lin.weight, n_in, n_out, gen)
        nn.init.zeros_(lin.bias)
        if i == len(sizes) - 2 and out_scale != 1.0:
            with torch.no_grad():
                lin.weight.mul_(out_scale)
        layers += [lin, nn.ReLU() if i < len(sizes) - 2 else nn.Tanh()]
    return nn.Sequential(*layers)


class TwinCritic(nn.Module):
    """Two independent critics Q_k(s, a), k = 0, 1, evaluated in one fused forward.

    Layer ``l`` holds ``weight_l`` of shape (2, fan_in, fan_out) and ``bias_l`` (2, 1, fan_out);
    slice ``[k]`` belongs to critic ``k`` only. Each slice is Glorot-uniform initialised with its
    own fans; biases zero. ``form`` is :attr:`TD3Config.critic_form`: "plain" networks take
    concat(s, a) and end in Q; "advantage" networks take s and end in [V, g, h] (1 + m + m
    outputs), and the forward needs ``mu``, the policy's actions at ``obs``.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...],
                 gen: torch.Generator, form: str = "plain") -> None:
        super().__init__()
        self.form, self.act_dim = form, int(act_dim)
        sizes = (obs_dim + act_dim, *hidden, 1) if form == "plain" else (obs_dim, *hidden, 1 + 2 * act_dim)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            w = torch.empty(2, n_in, n_out)
            for k in range(2):
                _glorot_(w[k], n_in, n_out, gen)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.zeros(2, 1, n_out)))

    def _q(self, out: torch.Tensor, act: torch.Tensor, mu: torch.Tensor | None) -> torch.Tensor:
        if self.form == "plain":
            return out.squeeze(-1)
        if mu is None:
            raise ValueError("an advantage-form critic needs mu, the policy's actions")
        m = self.act_dim
        dev = act - mu
        curvature = torch.nn.functional.softplus(out[..., 1 + m:])
        return out[..., 0] + (out[..., 1:1 + m] * dev).sum(-1) - 0.5 * (curvature * dev.square()).sum(-1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor, mu: torch.Tensor | None = None) -> torch.Tensor:
        """(B, obs_dim), (B, act_dim)[, (B, act_dim)] -> (2, B): both critics' values."""
        x = (torch.cat((obs, act), dim=-1) if self.form == "plain" else obs).expand(2, -1, -1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = torch.relu(x)
        return self._q(x, act, mu)

    def q1(self, obs: torch.Tensor, act: torch.Tensor, mu: torch.Tensor | None = None) -> torch.Tensor:
        """(B,) values of the first critic only (the actor's objective)."""
        x = torch.cat((obs, act), dim=-1) if self.form == "plain" else obs
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.addmm(b[0], x, w[0])
            if i < last:
                x = torch.relu(x)
        return self._q(x, act, mu)


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------

def clip_grad_per_tensor_(grads: list[torch.Tensor], max_norm: float) -> None:
    """Clip each gradient tensor to l2 norm ``max_norm`` on its own, in place.

    Same coefficient as ``torch.nn.utils.clip_grad_norm_(p, max_norm)`` called once per tensor
    (``min(1, max_norm / (norm + 1e-6))``), computed for all tensors with two foreach kernels."""
    norms = torch._foreach_norm(grads)
    coefs = [torch.clamp(max_norm / (n + 1e-6), max=1.0) for n in norms]
    torch._foreach_mul_(grads, coefs)


def _clip_critic_grads_(critic: TwinCritic, max_norm: float) -> None:
    """Per-tensor clipping of the twin critic: the tensors are the slices W[k], b[k] of each
    stacked parameter, i.e. exactly the parameter tensors of two separate critic networks."""
    grads = [s for p in critic.parameters() if p.grad is not None for s in p.grad.unbind(0)]
    clip_grad_per_tensor_(grads, max_norm)


def _param_groups(module: nn.Module, weight_decay: float, decay_biases: bool) -> list[dict]:
    weights, biases = [], []
    for name, p in module.named_parameters():
        (biases if "bias" in name else weights).append(p)
    return [{"params": weights, "weight_decay": weight_decay},
            {"params": biases, "weight_decay": weight_decay if decay_biases else 0.0}]


def _as_f32(x: Any, device: torch.device) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.to(device=device, dtype=torch.float32)
    return torch.as_tensor(np.asarray(x, dtype=np.float32), device=device)


def _field(batch: Any, name: str) -> Any:
    return batch[name] if isinstance(batch, Mapping) else getattr(batch, name)


# ---------------------------------------------------------------------------------------------
# Agent
# ---------------------------------------------------------------------------------------------

class TD3:
    """The TD3 agent: networks, targets, optimisers, noise schedules and counters.

    Counters (all saved by :meth:`state_dict`): ``agent_steps`` (calls of :meth:`step`),
    ``critic_updates`` (calls of :meth:`update`), ``actor_updates``, ``target_updates``.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: TD3Config | None = None) -> None:
        self.cfg = cfg = config if config is not None else TD3Config.study()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.device = torch.device(cfg.device)

        # seeds: one torch generator for initialisation then target smoothing noise, one numpy
        # generator for the exploration noise (act() works in numpy)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.np_rng = np.random.default_rng(cfg.seed)

        actor_hidden = cfg.hidden if cfg.actor_hidden is None else cfg.actor_hidden
        self.actor = make_actor(self.obs_dim, self.act_dim, actor_hidden, self.gen,
                                cfg.actor_out_scale).to(self.device)
        self.critic = TwinCritic(self.obs_dim, self.act_dim, cfg.hidden, self.gen,
                                 cfg.critic_form).to(self.device)
        self.actor_target = make_actor(self.obs_dim, self.act_dim, actor_hidden,
                                       torch.Generator()).to(self.device)
        self.critic_target = TwinCritic(self.obs_dim, self.act_dim, cfg.hidden,
                                        torch.Generator(), cfg.critic_form).to(self.device)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic_target.load_state_dict(self.critic.state_dict())
        for p in (*self.actor_target.parameters(), *self.critic_target.parameters()):
            p.requires_grad_(False)

        # fused Adam: the same update rule (L2 added to the gradient) in one kernel per optimiser
        # step instead of a dozen foreach calls (about 15 % of an update at these sizes)
        fused = {"fused": True} if self.device.type == "cpu" else {}
        self.actor_opt = torch.optim.Adam(
            _param_groups(self.actor, cfg.weight_decay, cfg.decay_biases), lr=cfg.actor_lr,
            betas=cfg.adam_betas, eps=cfg.adam_eps, **fused)
        self.critic_opt = torch.optim.Adam(
            _param_groups(self.critic, cfg.weight_decay, cfg.decay_biases), lr=cfg.critic_lr,
            betas=cfg.adam_betas, eps=cfg.adam_eps, **fused)

        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._online = [*self._actor_params, *self._critic_params]
        self._targets = [*self.actor_target.parameters(), *self.critic_target.parameters()]

        # the lean update works on these same modules and optimisers (td3_lean.LeanUpdate)
        # update_impl: the implementation update() runs, "auto" resolved
        self._lean = None
        self.update_impl = cfg.update_impl if cfg.update_impl != "auto" else (
            "lean" if cfg.lean_update_supported() else "plain")
        if self.update_impl == "lean":
            from .td3_lean import LeanUpdate
            self._lean = LeanUpdate(self)

        self.explore_std = float(cfg.explore_std)
        self.smooth_std = float(cfg.smooth_std)
        self.agent_steps = 0
        self.critic_updates = 0
        self.actor_updates = 0
        self.target_updates = 0

    # -- acting ------------------------------------------------------------------------------

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """Action(s) in [-1, 1] for ``obs`` of shape (obs_dim,) or (N, obs_dim), float64.

        ``explore=True`` adds N(0, explore_std^2) noise (the current, decayed std) and clips to
        [-1, 1]; ``explore=False`` is the deterministic policy. Does not advance any counter."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        with torch.no_grad():
            a = self.actor(x).cpu().numpy().astype(np.float64)
        if explore and self.explore_std > 0:
            a = np.clip(a + self.explore_std * self.np_rng.standard_normal(a.shape), -1.0, 1.0)
        return a

    # -- one agent step ----------------------------------------------------------------------

    def step(self) -> bool:
        """Advance one agent step (call once per environment transition, after its updates):
        decay both noise stds, and with ``target_update_on == "agent_steps"`` soft-update the
        targets every ``target_update_every`` agent steps once learning has started.
        Returns whether the targets were updated."""
        cfg = self.cfg
        self.agent_steps += 1
        self.explore_std = max(self.explore_std * (1.0 - cfg.explore_std_decay),
                               cfg.explore_std_min)
        self.smooth_std = max(self.smooth_std * (1.0 - cfg.smooth_std_decay), cfg.smooth_std_min)
        if (cfg.target_update_on == "agent_steps" and self.critic_updates > 0
                and self.agent_steps % cfg.target_update_every == 0):
            self.soft_update()
            return True
        return False

    def soft_update(self) -> None:
        """theta_targ <- theta_targ + tau (theta - theta_targ) for all target parameters."""
        with torch.no_grad():
            torch._foreach_lerp_(self._targets, self._online, self.cfg.tau)
        self.target_updates += 1

    # -- one learning update -----------------------------------------------------------------

    @torch.no_grad()
    def batch_and_target(self, batch: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The batch's observations and actions as float32 tensors and its TD target y = r +
        gamma^n (1 - terminated) Q_targ(s', clip(mu_targ(s') + clipped smoothing noise)), with
        clipped double Q (``target_q``); draws the smoothing noise from :attr:`gen`. Shared by
        the plain and the lean update, which must compute it identically."""
        cfg, dev = self.cfg, self.device
        obs = _as_f32(_field(batch, "obs"), dev)
        act = _as_f32(_field(batch, "action"), dev)
        rew = _as_f32(_field(batch, "reward"), dev).reshape(-1)
        next_obs = _as_f32(_field(batch, "next_obs"), dev)
        not_done = 1.0 - _as_f32(_field(batch, "terminated"), dev).reshape(-1)
        noise = torch.randn(act.shape, generator=self.gen).to(dev)
        noise = (noise * self.smooth_std).clamp_(-cfg.smooth_clip, cfg.smooth_clip)
        mu_next = self.actor_target(next_obs)
        next_act = (mu_next + noise).clamp_(-1.0, 1.0)
        q_both = self.critic_target(next_obs, next_act, mu_next)
        q_next = q_both.amin(dim=0) if cfg.target_q == "min" else q_both.mean(dim=0)
        return obs, act, rew + cfg.gamma ** cfg.n_step * not_done * q_next

    def update(self, batch: Any, is_weights: np.ndarray | None = None) -> dict[str, Any]:
        """One critic update, and an actor update every ``policy_delay``-th call.

        ``batch``: an object or mapping with ``obs`` (M, obs_dim), ``action`` (M, act_dim),
        ``reward`` (M,), ``next_obs`` (M, obs_dim), ``terminated`` (M,) (1 = no bootstrap; a
        time-limit end is a truncation and must be 0), e.g. a
        :class:`controllers.learning.replay.ReplayBatch`. ``is_weights``: (M,) importance-sampling
        weights or None (uniform replay).

        Returns ``critic_loss`` (float, L_1 + L_2), ``actor_loss`` (float, NaN when the actor
        was not updated), ``actor_updated`` (bool), ``q_mean`` (mean of Q1), and ``td_abs``:
        (M,) float32 numpy array of ``max(|delta_1|, |delta_2|)``, the new priorities.

        With :attr:`update_impl` "lean" the same update runs without autograd
        (:class:`controllers.learning.td3_lean.LeanUpdate`)."""
        if self._lean is not None:
            return self._lean(batch, is_weights)
        cfg, dev = self.cfg, self.device
        obs, act, y = self.batch_and_target(batch)
        with torch.no_grad():
            mu = self.actor(obs) if cfg.critic_form == "advantage" else None

        # critic update: both critics in one fused forward, per-critic loss 1/(2M) sum w delta^2
        q = self.critic(obs, act, mu)                                # (2, M)
        delta = q - y
        sq = delta.square()
        if is_weights is not None:
            sq = sq * _as_f32(is_weights, dev).reshape(1, -1)
        critic_loss = 0.5 * sq.mean(dim=1).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        if cfg.grad_clip is not None:
            _clip_critic_grads_(self.critic, cfg.grad_clip)
        self.critic_opt.step()
        self.critic_updates += 1

        # delayed actor update: maximise Q1(s, pi(s)); gradients w.r.t. the actor only
        actor_loss_value = float("nan")
        actor_updated = self.critic_updates % cfg.policy_delay == 0 and self.critic_updates > cfg.actor_starts
        if actor_updated:
            pi = self.actor(obs)
            q_pi = self.critic.q1(obs, pi, pi.detach())
            if cfg.bc_alpha is None:
                actor_loss = -q_pi.mean()
            else:
                lam = cfg.bc_alpha / q_pi.abs().mean().detach().clamp_min(1e-12)
                actor_loss = -lam * q_pi.mean() + (pi - act).square().mean()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=self._actor_params)
            if cfg.grad_clip is not None:
                clip_grad_per_tensor_([p.grad for p in self._actor_params], cfg.grad_clip)
            self.actor_opt.step()
            self.actor_updates += 1
            actor_loss_value = actor_loss.item()
            if cfg.target_update_on == "policy_update":
                self.soft_update()

        with torch.no_grad():
            td_abs = delta.detach().abs().amax(dim=0).cpu().numpy()
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss_value,
                "actor_updated": actor_updated, "q_mean": q[0].mean().item(), "td_abs": td_abs}

    # -- checkpointing -----------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Everything needed for an exact resume: networks, targets, optimisers, noise stds,
        counters, both RNG states, and the configuration (for checking)."""
        return {
            "config": self.cfg.to_dict(),
            "obs_dim": self.obs_dim, "act_dim": self.act_dim,
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "explore_std": self.explore_std, "smooth_std": self.smooth_std,
            "agent_steps": self.agent_steps, "critic_updates": self.critic_updates,
            "actor_updates": self.actor_updates, "target_updates": self.target_updates,
            "torch_rng": self.gen.get_state(), "np_rng": self.np_rng.bit_generator.state,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output into an agent built with the same dimensions and
        network sizes (the configuration of ``self`` is kept; a differing hidden size or
        dimension raises)."""
        if (state["obs_dim"], state["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"checkpoint is for obs_dim/act_dim {state['obs_dim']}/"
                             f"{state['act_dim']}, agent has {self.obs_dim}/{self.act_dim}")
        for key in ("hidden", "actor_hidden"):
            saved = state["config"].get(key)
            saved = None if saved is None else tuple(saved)
            if saved != getattr(self.cfg, key):
                raise ValueError(f"checkpoint {key} {saved} != {getattr(self.cfg, key)}")
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.explore_std = float(state["explore_std"])
        self.smooth_std = float(state["smooth_std"])
        self.agent_steps = int(state["agent_steps"])
        self.critic_updates = int(state["critic_updates"])
        self.actor_updates = int(state["actor_updates"])
        self.target_updates = int(state["target_updates"])
        self.gen.set_state(state["torch_rng"])
        self.np_rng.bit_generator.state = state["np_rng"]


# ---------------------------------------------------------------------------------------------
# Timing (python -m controllers.learning.td3)
# ---------------------------------------------------------------------------------------------

def time_update(batch_size: int = 512, hidden: tuple[int, ...] = (64, 32), obs_dim: int = 8,
                act_dim: int = 2, n: int = 300, threads: int | None = 1,
                update_impl: str = "auto") -> float:
    """Median seconds per :meth:`TD3.update` on random data (study preset otherwise, with the
    given :attr:`TD3Config.update_impl`; benchmarks/bench_update.py times plain and lean side
    by side)."""
    if threads is not None:
        torch.set_num_threads(threads)
    torch.set_flush_denormal(True)      # as the trainer does (controllers/learning/train.py)
    agent = TD3(obs_dim, act_dim, TD3Config.study().with_overrides(
        {"batch_size": batch_size, "hidden": hidden, "update_impl": update_impl}))
    rng = np.random.default_rng(0)
    batch = {"obs": rng.standard_normal((batch_size, obs_dim)),
             "action": rng.uniform(-1, 1, (batch_size, act_dim)),
             "reward": rng.standard_normal(batch_size),
             "next_obs": rng.standard_normal((batch_size, obs_dim)),
             "terminated": np.zeros(batch_size)}
    w = rng.uniform(0.1, 1, batch_size)
    for _ in range(30):
        agent.update(batch, w)
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        agent.update(batch, w)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


if __name__ == "__main__":  # pragma: no cover
    for impl in ("plain", "lean"):
        print(f"TD3.update ({impl}), batch 512, hidden (64, 32): "
              f"{time_update(update_impl=impl) * 1e3:.3f} ms (median)")
