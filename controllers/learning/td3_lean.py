"""The lean TD3 update (``update_impl: lean``): :meth:`TD3.update` without autograd.

Why: at the trainer's sizes (batch 512, obs 9, act 3, 64-32 critics, a linear or 64-32 actor)
the matrix products of one update take a third to a half of its time; the rest is framework work
around them: autograd recording the forward graph and running its engine backward, the
optimiser's Python ``step`` (parameter grouping, state look-ups) and ``zero_grad``, and the
per-tensor clipping coefficient computed tensor by tensor. Here the same update is written out
by hand with the SAME tensor operations autograd would run (the backward formulas of
``baddbmm``, ``addmm``, ReLU, tanh, mean, square as torch's derivatives.yaml states them, in the
same operand order and memory layout), the clipping coefficients for all tensors of a network in
one vector, and ``torch._fused_adam_`` called directly on the optimisers' own parameter groups
and state, which is what ``torch.optim.Adam(fused=True).step`` calls. Hence the result is the
plain update's bit for bit (tests/test_td3_lean.py checks losses, parameters, targets and Adam
state for equality after many updates), in 1/1.5 to 1/1.7 of the time
(benchmarks/bench_update.py; docs/training.md, "The update's speed").

Nothing is copied: the lean update reads and writes the agent's own parameters and optimiser
state, so acting, the exported policy, ``soft_update`` and checkpoints are those of the plain
update, and the two implementations can be switched between runs (or in one).

Supported: everything of :meth:`TD3.update` except ``critic_form: advantage`` and devices other
than the CPU, which :class:`~controllers.learning.td3.TD3Config` refuses for ``lean``.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from . import td3 as _td3


class LeanUpdate:
    """The update of one :class:`~controllers.learning.td3.TD3` agent, bound to its networks
    and optimisers (built once by the agent). It holds no training state of its own, only
    scratch: gradient buffers and lists of the optimisers' state tensors."""

    def __init__(self, agent: "_td3.TD3") -> None:
        self.agent = agent
        self.actor_layers = self._linear_layers(agent.actor)
        # the critic's parameters as tuples: indexing its nn.ParameterLists costs about 5 us a
        # time (a sizeable part of the update at these sizes); load_state_dict copies into these
        # same tensors, so the tuples stay valid
        self.critic_weights = tuple(agent.critic.weights)
        self.critic_biases = tuple(agent.critic.biases)
        self._coef_cache: dict[int, torch.Tensor] = {}
        # gradients are written into these (out=), in parameters() order, so that the slices
        # clipped one by one and the lists handed to Adam are built once, not per update
        self.critic_grads = [torch.zeros_like(p) for p in agent._critic_params]
        self.actor_grads = [torch.zeros_like(p) for p in agent._actor_params]
        self._critic_clip = self._clip_plan([s for g in self.critic_grads for s in g.unbind(0)])
        self._actor_clip = self._clip_plan(self.actor_grads)
        self._adam_lists: dict[int, list] = {}

    @staticmethod
    def _linear_layers(seq: nn.Sequential) -> list[tuple[torch.Tensor, torch.Tensor, bool]]:
        """(weight, bias, is_last) of each Linear of an actor built by make_actor, whose layers
        alternate Linear and ReLU and end in Linear, Tanh."""
        lins = [m for m in seq if isinstance(m, nn.Linear)]
        return [(lin.weight, lin.bias, i == len(lins) - 1) for i, lin in enumerate(lins)]

    # -- forward passes (the modules' own operations, activations kept) --------------------

    @staticmethod
    def _actor_forward(layers, x: torch.Tensor) -> list[torch.Tensor]:
        """nn.Sequential(Linear, ReLU, ..., Linear, Tanh) as F.linear runs it (addmm with
        the transposed weight); returns [input, output of each layer's activation]."""
        outs = [x]
        for weight, bias, last in layers:
            x = torch.addmm(bias, x, weight.t())
            x = torch.tanh(x) if last else torch.relu(x)
            outs.append(x)
        return outs

    def _twin_forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """TwinCritic.forward (plain form) on its (2, B, in) input; returns [input, each
        layer's output after its ReLU, the (2, B, 1) output]."""
        outs = [x]
        last = len(self.critic_weights) - 1
        for i, (w, b) in enumerate(zip(self.critic_weights, self.critic_biases)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = torch.relu(x)
            outs.append(x)
        return outs

    # -- backward passes (autograd's formulas) ----------------------------------------------

    def _twin_backward(self, outs: list[torch.Tensor], grad: torch.Tensor) -> list[torch.Tensor]:
        """Gradients of the stacked critic parameters, in ``critic.parameters()`` order
        (weights, then biases), from dL/d(output) ``grad`` (2, B, 1). baddbmm(b, x, w):
        db = sum over the batch (broadcast reduction), dw = x^T bmm grad, dx = grad bmm w^T;
        ReLU: threshold_backward on its output."""
        weights = self.critic_weights
        n = len(weights)
        gw, gb = self.critic_grads[:n], self.critic_grads[n:]
        for i in range(n - 1, -1, -1):
            torch.sum(grad, [1], keepdim=True, out=gb[i])
            torch.bmm(outs[i].transpose(1, 2), grad, out=gw[i])
            if i > 0:
                grad = torch.ops.aten.threshold_backward(grad.bmm(weights[i].transpose(1, 2)), outs[i], 0)
        return self.critic_grads

    @staticmethod
    def _mm_mat1_grad(grad: torch.Tensor, mat1: torch.Tensor, mat2: torch.Tensor) -> torch.Tensor:
        """addmm's gradient for mat1 (torch's mm_mat1_backward, including its column-major case)."""
        if mat1.stride(0) == 1 and mat1.stride(1) == mat1.shape[0]:
            return mat2.mm(grad.t()).t()
        return grad.mm(mat2.t())

    def _q1_input_grad(self, outs: list[torch.Tensor], grad: torch.Tensor) -> torch.Tensor:
        """dL/d(input) of TwinCritic.q1 (addmm(b[0], x, w[0]) per layer, ReLU between) from
        dL/dq (B, 1); the critic's own gradients are not needed (the actor loss's backward
        is restricted to the actor's parameters)."""
        weights = self.critic_weights
        for i in range(len(weights) - 1, -1, -1):
            grad = self._mm_mat1_grad(grad, outs[i], weights[i][0])
            if i > 0:
                grad = torch.ops.aten.threshold_backward(grad, outs[i], 0)
        return grad

    def _actor_backward(self, outs: list[torch.Tensor], grad: torch.Tensor) -> list[torch.Tensor]:
        """Gradients of the actor's parameters in ``actor.parameters()`` order (W0, b0, W1, ...)
        from dL/d(action) ``grad``. F.linear = addmm(b, x, W^T): dW = (grad^T mm x) through the
        transpose, db = sum over the batch; tanh: tanh_backward; ReLU: threshold_backward."""
        layers = self.actor_layers
        grads = self.actor_grads
        grad = torch.ops.aten.tanh_backward(grad, outs[-1])
        for i in range(len(layers) - 1, -1, -1):
            weight = layers[i][0]
            torch.sum(grad, [0], keepdim=True, out=grads[2 * i + 1].view(1, -1))
            # torch's mm_mat2_backward takes its column-major branch here (mat2 = weight.t()
            # always is column-major): grad^T mm x, transposed back by t()'s backward
            torch.mm(grad.t(), outs[i], out=grads[2 * i])
            if i > 0:
                grad = torch.ops.aten.threshold_backward(self._mm_mat1_grad(grad, outs[i], weight.t()),
                                                         outs[i], 0)
        return grads

    # -- clipping and Adam ------------------------------------------------------------------

    @staticmethod
    def _clip_plan(grads: list[torch.Tensor]) -> tuple[list[torch.Tensor], torch.Tensor, list[torch.Tensor]]:
        """(the tensors clipped one by one, a buffer for their coefficients, its elements)."""
        coefs = torch.empty(len(grads))
        return grads, coefs, list(coefs.unbind(0))

    @staticmethod
    def _clip_(plan, max_norm: float) -> None:
        """td3.clip_grad_per_tensor_ with the coefficients min(1, max_norm / (norm + 1e-6))
        computed for all tensors at once: the same float32 operations element by element
        (``max_norm / t`` is ``t.reciprocal() * max_norm`` in torch)."""
        grads, coefs, coef_list = plan
        torch.stack(torch._foreach_norm(grads), out=coefs)
        coefs.add_(1e-6).reciprocal_().mul_(max_norm).clamp_(max=1.0)
        torch._foreach_mul_(grads, coef_list)

    def _adam_step(self, opt: torch.optim.Adam, params: list[torch.Tensor],
                   grads: list[torch.Tensor]) -> None:
        """``opt.step()`` for a fused Adam whose parameter ``params[k]`` has gradient
        ``grads[k]``: per parameter group, the state steps + 1 and one ``torch._fused_adam_``
        call, with the state initialised as Adam does lazily (zeros, a float32 step). The
        lists are kept while the optimiser's state tensors stay the same ones (a
        ``load_state_dict`` replaces them)."""
        lists = self._adam_lists.get(id(opt))
        if lists is None or any(opt.state[g[0][0]].get("exp_avg") is not g[2][0] for g in lists if g[0]):
            grad_of = {id(p): g for p, g in zip(params, grads)}
            lists = []
            for group in opt.param_groups:
                ps, m, v, steps = list(group["params"]), [], [], []
                for p in ps:
                    state = opt.state[p]
                    if len(state) == 0:
                        state["step"] = torch.zeros((), dtype=torch.float32, device=p.device)
                        state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                        state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                    m.append(state["exp_avg"])
                    v.append(state["exp_avg_sq"])
                    steps.append(state["step"])
                lists.append((ps, [grad_of[id(p)] for p in ps], m, v, steps, group))
            self._adam_lists[id(opt)] = lists
        for ps, gs, m, v, steps, group in lists:
            if not ps:
                continue
            beta1, beta2 = group["betas"]
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(ps, gs, m, v, [], steps, amsgrad=False, lr=group["lr"],
                               beta1=beta1, beta2=beta2, weight_decay=group["weight_decay"],
                               eps=group["eps"], maximize=False, grad_scale=None, found_inf=None)

    # -- the update -------------------------------------------------------------------------

    def _grad_scale(self, n: int) -> torch.Tensor:
        """fl(0.5 / n): the critic loss's gradient before the weights, as mean's backward
        forms it (0.5 from the loss's factor, divided by the batch size)."""
        if n not in self._coef_cache:
            self._coef_cache[n] = torch.tensor(0.5, dtype=torch.float32).div(n)
        return self._coef_cache[n]

    @torch.no_grad()
    def __call__(self, batch: Any, is_weights: np.ndarray | None) -> dict[str, Any]:
        """One update: arguments, effects and the returned dict as :meth:`TD3.update`."""
        agent = self.agent
        cfg, dev = agent.cfg, agent.device
        # the TD target exactly as the plain update forms it (the target networks through their
        # modules: no backward needs their activations)
        obs, act, y = agent.batch_and_target(batch)
        n = obs.shape[0]

        # critic loss 0.5 * sum_k mean_i w_i delta_k,i^2 and its gradient w.r.t. Q:
        # (0.5 / M) * w * (2 * delta), the factors in the order autograd multiplies them
        outs = self._twin_forward(torch.cat((obs, act), dim=-1).expand(2, -1, -1))
        q = outs[-1].squeeze(-1)
        delta = q - y
        sq = delta.square()
        scale = self._grad_scale(n).expand(2, n)
        if is_weights is not None:
            w = _td3._as_f32(is_weights, dev).reshape(1, -1)
            sq = sq * w
            scale = scale * w
        critic_loss = 0.5 * sq.mean(dim=1).sum()
        grad_q = (scale * (delta * 2)).unsqueeze(-1)
        critic_grads = self._twin_backward(outs, grad_q)
        if cfg.grad_clip is not None:
            self._clip_(self._critic_clip, cfg.grad_clip)
        self._adam_step(agent.critic_opt, agent._critic_params, critic_grads)
        agent.critic_updates += 1

        # delayed actor update through the updated first critic
        actor_loss_value = float("nan")
        actor_updated = (agent.critic_updates % cfg.policy_delay == 0
                         and agent.critic_updates > cfg.actor_starts)
        if actor_updated:
            a_outs = self._actor_forward(self.actor_layers, obs)
            pi = a_outs[-1]
            q_outs = [torch.cat((obs, pi), dim=-1)]
            x = q_outs[0]
            last = len(self.critic_weights) - 1
            for i, (cw, cb) in enumerate(zip(self.critic_weights, self.critic_biases)):
                x = torch.addmm(cb[0], x, cw[0])
                if i < last:
                    x = torch.relu(x)
                q_outs.append(x)
            q_pi = x.squeeze(-1)
            obs_dim = obs.shape[1]
            if cfg.bc_alpha is None:
                actor_loss = -q_pi.mean()
                # d(-mean q)/dq = (-1 expanded) / M, as mean's backward forms it
                grad_qpi = torch.full((n,), -1.0).div_(n).unsqueeze(-1)
                grad_pi = self._q1_input_grad(q_outs, grad_qpi).narrow(1, obs_dim, pi.shape[1])
            else:
                lam = cfg.bc_alpha / q_pi.abs().mean().clamp_min(1e-12)
                neg_lam = -lam
                dev_pi = pi - act
                actor_loss = neg_lam * q_pi.mean() + dev_pi.square().mean()
                grad_qpi = neg_lam.expand(n).div(n).unsqueeze(-1)
                grad_pi = self._q1_input_grad(q_outs, grad_qpi).narrow(1, obs_dim, pi.shape[1])
                grad_bc = torch.ones(()).expand(dev_pi.shape).div(dev_pi.numel()) * (dev_pi * 2)
                grad_pi = grad_pi + grad_bc
            actor_grads = self._actor_backward(a_outs, grad_pi)
            if cfg.grad_clip is not None:
                self._clip_(self._actor_clip, cfg.grad_clip)
            self._adam_step(agent.actor_opt, agent._actor_params, actor_grads)
            agent.actor_updates += 1
            actor_loss_value = actor_loss.item()
            if cfg.target_update_on == "policy_update":
                agent.soft_update()

        td_abs = delta.abs().amax(dim=0).cpu().numpy()
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss_value,
                "actor_updated": actor_updated, "q_mean": q[0].mean().item(), "td_abs": td_abs}
