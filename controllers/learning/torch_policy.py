"""A :class:`~controllers.runtime.policy.Policy` to and from torch: :func:`from_torch` reads a
trained actor (an ``nn.Sequential`` of ``Linear``/``ReLU``/``Tanh`` layers) into a policy file
object, :func:`to_torch` builds the equivalent float64 network (with the normalisation and the
action scaling as modules). The runtime half (:mod:`controllers.runtime.policy`) needs no torch.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from controllers.runtime.policy import STD_FLOOR, Policy


class Normalize(nn.Module):
    """z = (x - mean) / clamp(std, min=STD_FLOOR): the policy's observation normalisation."""

    def __init__(self, mean: np.ndarray, std: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(np.asarray(mean), dtype=torch.float64))
        self.register_buffer("std", torch.tensor(np.asarray(std), dtype=torch.float64))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / torch.clamp(self.std, min=STD_FLOOR)


class ActionScale(nn.Module):
    """a = offset + scale * x: the policy's action scaling."""

    def __init__(self, scale: np.ndarray, offset: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("scale", torch.tensor(np.asarray(scale), dtype=torch.float64))
        self.register_buffer("offset", torch.tensor(np.asarray(offset), dtype=torch.float64))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.offset + self.scale * x


def to_torch(policy: Policy) -> nn.Sequential:
    """The equivalent float64 ``nn.Sequential``: Normalize, (Linear, act)*, Linear, Tanh, ActionScale."""
    layers: list[nn.Module] = [Normalize(policy.obs_mean, policy.obs_std)]
    n_layers = len(policy.weights)
    for k, (w, b) in enumerate(zip(policy.weights, policy.biases)):
        linear = nn.Linear(w.shape[1], w.shape[0], dtype=torch.float64)
        with torch.no_grad():
            linear.weight.copy_(torch.from_numpy(w))
            linear.bias.copy_(torch.from_numpy(b))
        layers.append(linear)
        if k < n_layers - 1:
            layers.append(nn.ReLU() if policy.hidden_activation == "relu" else nn.Tanh())
    layers.append(nn.Tanh())
    layers.append(ActionScale(policy.action_scale, policy.action_offset))
    return nn.Sequential(*layers)


def from_torch(
    actor: nn.Module,
    *,
    obs_mean: np.ndarray | float | None = None,
    obs_std: np.ndarray | float | None = None,
    action_scale: np.ndarray | float | None = None,
    action_offset: np.ndarray | float | None = None,
    obs_names: Sequence[str] | None = None,
    action_names: Sequence[str] | None = None,
    config: dict[str, Any] | None = None,
) -> Policy:
    """A Policy from a torch ``nn.Sequential`` of Linear layers separated by one kind of
    activation (ReLU or Tanh) and ending in Tanh.

    The sequence may also start with the Normalize and end with the ActionScale modules of
    :func:`to_torch`; their statistics are used unless given explicitly here (missing ones
    default to the identity normalisation / scaling).
    """
    if not isinstance(actor, nn.Sequential):
        raise ValueError(f"from_torch needs an nn.Sequential, got {type(actor).__name__}")
    modules = list(actor)
    stats: dict[str, np.ndarray] = {}
    if modules and isinstance(modules[0], Normalize):
        stats["obs_mean"] = modules[0].mean.detach().cpu().double().numpy().copy()
        stats["obs_std"] = modules[0].std.detach().cpu().double().numpy().copy()
        modules = modules[1:]
    if modules and isinstance(modules[-1], ActionScale):
        stats["action_scale"] = modules[-1].scale.detach().cpu().double().numpy().copy()
        stats["action_offset"] = modules[-1].offset.detach().cpu().double().numpy().copy()
        modules = modules[:-1]
    if not modules or not isinstance(modules[-1], nn.Tanh):
        raise ValueError("the actor must end with nn.Tanh (the policy's output activation)")
    modules = modules[:-1]
    weights: list[np.ndarray] = []
    biases: list[np.ndarray] = []
    activations: set[str] = set()
    expect_linear = True
    for index, module in enumerate(modules):
        if expect_linear:
            if not isinstance(module, nn.Linear):
                raise ValueError(f"actor layer {index} is {type(module).__name__}, expected nn.Linear")
            w = module.weight.detach().cpu().double().numpy().copy()
            b = (module.bias.detach().cpu().double().numpy().copy()
                 if module.bias is not None else np.zeros(w.shape[0]))
            if weights and w.shape[1] != weights[-1].shape[0]:
                raise ValueError(f"actor layer {index} takes {w.shape[1]} inputs but the previous layer gives {weights[-1].shape[0]}")
            weights.append(w)
            biases.append(b)
        else:
            if isinstance(module, nn.ReLU):
                activations.add("relu")
            elif isinstance(module, nn.Tanh):
                activations.add("tanh")
            else:
                raise ValueError(f"actor layer {index} is {type(module).__name__}, expected nn.ReLU or nn.Tanh")
        expect_linear = not expect_linear
    if not weights or expect_linear:
        raise ValueError("the actor must be Linear layers separated by activations, with a Linear before the final Tanh")
    if len(activations) > 1:
        raise ValueError("all hidden activations must be the same (all ReLU or all Tanh)")
    explicit = {"obs_mean": obs_mean, "obs_std": obs_std, "action_scale": action_scale, "action_offset": action_offset}
    defaults = {"obs_mean": 0.0, "obs_std": 1.0, "action_scale": 1.0, "action_offset": 0.0}
    values = {k: (v if v is not None else stats.get(k, defaults[k])) for k, v in explicit.items()}
    return Policy(
        layer_sizes=[weights[0].shape[1]] + [w.shape[0] for w in weights],
        weights=weights, biases=biases,
        hidden_activation=activations.pop() if activations else "tanh",
        obs_names=list(obs_names) if obs_names is not None else None,
        action_names=list(action_names) if action_names is not None else None,
        config=dict(config or {}),
        **values,
    )
