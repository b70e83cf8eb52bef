"""The DRL agent as a block: observation, normalisation, policy and action scaling evaluated
inside the compiled schedule from the policy's weight arrays (no torch call per step).

The training hook (exploration noise, transition recording) is not part of this block yet.
"""
from __future__ import annotations

import os

import numpy as np

from blocksim.block import INHERITED, Block, In, Out, Param, ParamError, WidthError
from blocksim.registry import register

from blocks.discrete import _period

from .policy import Policy, mlp_forward, pack, work_length


@register
class DRLAgent(Block):
    """Deterministic policy of a trained agent, acting at the block's sample period.

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | error | in | n | yes | the controlled errors (reference − measurement), in the units the policy was trained on |
    | action | out | m | | the scaled actions |
    | obs | out | 2n | | the observation: the errors and their integrals |

    Equations: at each hit k, with T the sample period, the observation is
    o(k) = [e(k), I(k)] with I(k+1) = clip(I(k) + T·e(k), −integral_limit, integral_limit),
    I(0) = 0; the action is a = offset + scale·tanh(MLP((o − mean)/std)), the policy file's
    network, normalisation and action scaling (``controllers/policy.py``). The policy's input
    size must be 2n and its output size m; both are fixed when the diagram is compiled, while
    the weights live in the parameter array (a trainer can rewrite them without recompiling).
    """

    type_name = "controllers.DRLAgent"
    params = {
        "policy": Param("path", required=True, structural=True, doc="policy file (.npz), relative to the diagram"),
        "integral_limit": Param("float", 1e6, min=0.0, doc="limit of each error integral"),
    }
    inputs = {"error": In(doc="controlled errors")}
    outputs = {"action": Out(width=1, doc="actions"), "obs": Out(width=1, doc="errors and their integrals")}
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        path = values["policy"]
        if not os.path.isfile(path):
            raise ParamError(f"parameter 'policy': no policy file '{path}'")
        try:
            self.policy = Policy.load(path)
        except ValueError as exc:
            raise ParamError(f"parameter 'policy': {exc}") from None
        sizes = self.policy.layer_sizes
        if sizes[0] % 2:
            raise ParamError(f"parameter 'policy': its input size {sizes[0]} is not 2n (errors and integrals)")
        self.n_err = sizes[0] // 2
        self.n_z = self.n_err + work_length(sizes)

    def output_ports(self):
        return {"action": Out(width=int(self.policy.layer_sizes[-1]), doc="actions"),
                "obs": Out(width=2 * self.n_err, doc="errors and their integrals")}

    def input_ports(self):
        return {"error": In(width=self.n_err, doc="controlled errors")}

    def configure(self, in_widths):
        w = in_widths.get("error")
        if w is not None and w != self.n_err:
            raise WidthError("error", f"input 'error' has width {w} but the policy expects {self.n_err} errors")
        return {"action": int(self.policy.layer_sizes[-1]), "obs": 2 * self.n_err}

    def pack(self):
        ts = _period(self)
        sizes = np.asarray(self.policy.layer_sizes, dtype=float)
        return np.concatenate([[ts, float(self.values["integral_limit"]), float(sizes.size)], sizes,
                               pack(self.policy)])

    # p = [T, limit, L+1, sizes[L+1], policy vector]; z = [integrals[n], scratch]; y = [action[m], obs[2n]]
    @staticmethod
    def output(t, x, z, u, p, y):
        n = u.size
        m = y.size - 2 * n
        for j in range(n):
            y[m + j] = u[j]
            y[m + n + j] = z[j]
        ns = int(p[2])
        mlp_forward(p[3 + ns:], p[3:3 + ns], y[m:], y[:m], z[n:])

    @staticmethod
    def update(t, x, z, u, p, y):
        lim = p[1]
        for j in range(u.size):
            v = z[j] + p[0] * u[j]
            if v > lim:
                v = lim
            elif v < -lim:
                v = -lim
            z[j] = v
