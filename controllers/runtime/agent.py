"""The DRL agent and its reward as blocks: observation, normalisation, policy and action scaling
evaluated inside the compiled schedule from the policy's weight arrays (no torch call per step),
with the training hook's half that lives in the loop (exploration noise, transition recording).
"""
from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from blocksim.block import INHERITED, Block, In, Out, Param, ParamError, WidthError
from blocksim.registry import register

from blocks.helpers import sample_period

from .policy import STD_FLOOR, Policy, mlp_forward, pack, packed_length, work_length
from .reward import Q1_AT_ZERO, Q_TOTAL, shaped_weight_sum, shaped_weights

#: Values of the agent's ``mode`` parameter (packed as their index).
AGENT_MODES = ("policy", "explore", "external")

#: Fixed part of the agent's parameter vector, before the layer sizes (sizes[0] is at _P_HEAD).
_P_HEAD = 10
(_P_PERIOD, _P_LIMIT, _P_MODE, _P_ROWS, _P_N_EXTRA, _P_HAS_HOLD, _P_REPEAT, _P_RANDOM_ROWS, _P_OBS_CLIP,
 _P_N_SIZES) = range(_P_HEAD)

#: Keys of a policy file's ``config`` that the block reads: how the policy was trained to run.
POLICY_ACTION_REPEAT = "action_repeat"
POLICY_OBS_CLIP = "obs_clip"


def policy_run_settings(policy: Policy) -> tuple[int | None, float]:
    """(action_repeat, obs_clip) recorded in a policy file's config: the agent periods per
    decision (None when the file records none: older files, which ran at 1) and the bound of the
    normalised observation (0: none). ValueError for values of the wrong kind."""
    cfg = policy.config
    repeat = cfg.get(POLICY_ACTION_REPEAT)
    if repeat is not None and (isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1):
        raise ValueError(f"its config's '{POLICY_ACTION_REPEAT}' must be a positive integer, got {repeat!r}")
    clip = cfg.get(POLICY_OBS_CLIP, 0.0)
    if isinstance(clip, bool) or not isinstance(clip, (int, float)) or not clip >= 0.0 or clip == float("inf"):
        raise ValueError(f"its config's '{POLICY_OBS_CLIP}' must be a finite number >= 0, got {clip!r}")
    return repeat, float(clip)


def clip_observation(obs: np.ndarray, mean: np.ndarray, std: np.ndarray, clip: float) -> np.ndarray:
    """The raw observation clipped so that its normalisation (o - mean) / std lies in [-clip, clip]
    (clip 0: unchanged), with the same arithmetic as the block's kernel, so that a trainer that
    normalises ``clip_observation(o)`` sees bit for bit what the deployed agent's network sees."""
    if clip <= 0.0:
        return obs
    s = np.maximum(std, STD_FLOOR)
    return np.minimum(np.maximum(obs, mean - clip * s), mean + clip * s)


@register
class DRLAgent(Block):
    """Policy of a (trained or training) agent, acting at the block's sample period.

    Equations: at each hit k, with T the sample period, the observation is
    o(k) = [e(k), I(k), x(k)] with I(k+1) = clip(I(k) + T·e(k), −integral_limit, integral_limit),
    I(0) = 0; the normalised action is a(k) = tanh(MLP((o − mean)/std)) ∈ [−1, 1] (the policy
    file's network and normalisation, ``controllers/runtime/policy.py``), and the output
    offset + scale·a. ``mode`` (a number in the parameter array, so a trainer switches it
    without recompiling): ``policy`` as above; ``explore`` a ← clip(a + n(k), −1, 1) with n(k)
    the k-th row of the noise table the trainer writes before each chunk; ``external``
    a = clip(a_ext, −1, 1) from the parameter array (how a Gymnasium environment acts).

    Decisions (``action_repeat`` = R, default 1): the action is chosen at every R-th hit (a
    decision) and held for the R − 1 hits between; the first hit after a hold is a decision.
    With R = 1 every hit is a decision. A policy file whose config records ``action_repeat``
    (a trainer writes it) sets R; the parameter, when given (> 0), must agree with it.

    Recording (``record_steps`` = C > 0): each decision, and each held hit, appends the row
    [o, a, r, valid] to a table of C rows in the block's discrete state (valid = 1 − hold);
    r is the mean of the reward input over the R hits that end at this row's hit (at a decision
    that follows decision j: r(jR+1) ... r(jR+R)), so transition j is (o_j, a_j, mean r, o_(j+1)).
    A hold during a decision marks the row it ends in invalid. The trainer reads the rows after a
    chunk and rewinds the counter. With R = 1: the row of every hit, r(k) itself.

    Observation clipping: a policy file whose config records ``obs_clip`` = c > 0 sees the
    observation clipped to mean ± c·std before its normalisation (the normalised observation in
    [−c, c], which keeps the network out of tanh saturation). Warm-up: in ``explore`` mode the
    first ``random_rows`` rows of the noise table (a number in the parameter array, 0 unless a
    trainer writes it) are the actions themselves (clipped to [−1, 1]) instead of noise added to
    the policy's: uniform random actions before learning starts.

    The policy's input size must be 2n + k and its output size m; both are fixed when the
    diagram is compiled, while the weights live in the parameter array.
    """

    type_name = "controllers.DRLAgent"
    params = {
        "policy": Param("path", required=True, structural=True, doc="policy file (.npz), relative to the diagram"),
        "integral_limit": Param("float", 1e6, min=0.0, doc="limit of each error integral"),
        "n_extra": Param("int", 0, min=0, structural=True, doc="number of extra observation inputs (port 'extra')"),
        "hold": Param("choice", "none", choices=("none", "level"), structural=True,
                      doc="'level': a 'hold' input; while > 0.5 the integrals and actions are zero"),
        "record_steps": Param("int", 0, min=0, structural=True,
                              doc="rows of the transition record (0: no recording, no 'reward' input)"),
        "mode": Param("choice", "policy", choices=AGENT_MODES,
                      doc="'policy', 'explore' (add the trainer's noise table) or 'external' (actions from outside)"),
        "action_repeat": Param("int", 0, min=0,
                               doc="agent periods per decision (the action is held between; the recorded reward "
                                   "is the mean over them); 0: the policy file's (1 when it records none)"),
    }
    # every port a diagram can give the block (the reference lists them); the instance's ports,
    # with their widths, are chosen in input_ports/output_ports
    inputs = {
        "error": In(doc="the controlled errors (reference − measurement), in the units the policy was trained on"),
        "extra": In(doc="only with ``n_extra`` = k > 0, width k: further measurements appended to the observation"),
        "hold": In(width=1, doc="only with ``hold: level``: while > 0.5 the integrals are zero, the actions are zero "
                                "and nothing is learnt"),
        "reward": In(width=1, feedthrough=False,
                     doc="only with ``record_steps`` > 0: the reward of arriving at this hit's observation"),
    }
    outputs = {"action": Out(doc="the scaled actions, width m (the policy's output size)"),
               "obs": Out(doc="the observation: the errors, their integrals, the extra inputs (width 2n + k)")}
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        path = values["policy"]
        if not os.path.exists(path):       # a directory or a device: Policy.load says what it is
            raise ParamError(f"parameter 'policy': no policy file '{path}'")
        try:
            self.policy = Policy.load(path)
        except ValueError as exc:
            raise ParamError(f"parameter 'policy': {exc}") from None
        sizes = self.policy.layer_sizes
        k = int(values["n_extra"])
        if sizes[0] <= k or (sizes[0] - k) % 2:
            raise ParamError(f"parameter 'policy': its input size {sizes[0]} is not 2n + n_extra = 2n + {k} "
                             "(errors, integrals, extra inputs)")
        self.n_err = (sizes[0] - k) // 2
        self.n_obs = sizes[0]
        self.n_act = sizes[-1]
        self.n_rec = int(values["record_steps"])
        try:
            recorded, self.obs_clip = policy_run_settings(self.policy)
        except ValueError as exc:
            raise ParamError(f"parameter 'policy': {exc}") from None
        given = int(values["action_repeat"])
        if given and recorded is not None and given != recorded:
            raise ParamError(f"parameter 'action_repeat' is {given} but the policy was trained to decide every "
                             f"{recorded} agent periods (its config's action_repeat); the agent must run as it "
                             f"was trained: set action_repeat: {recorded} or 0 (the policy's)")
        self.action_repeat = given or recorded or 1
        self.n_z = (self.n_err + 1 + self.n_rec * self.row_length + 2 + self.n_act + self.n_obs
                    + work_length(sizes))

    @property
    def row_length(self) -> int:
        """Numbers per recorded row: observation, normalised action, reward, valid."""
        return self.n_obs + self.n_act + 2

    def output_ports(self):
        return {"action": replace(self.outputs["action"], width=self.n_act),
                "obs": replace(self.outputs["obs"], width=self.n_obs)}

    def input_ports(self):
        ports = {"error": replace(self.inputs["error"], width=self.n_err)}
        if self.values["n_extra"] > 0:
            ports["extra"] = replace(self.inputs["extra"], width=int(self.values["n_extra"]))
        if self.values["hold"] == "level":
            ports["hold"] = self.inputs["hold"]
        if self.n_rec > 0:
            ports["reward"] = self.inputs["reward"]
        return ports

    def configure(self, in_widths):
        for port, want in (("error", self.n_err), ("extra", int(self.values["n_extra"]))):
            w = in_widths.get(port)
            if w is not None and w != want:
                raise WidthError(port, f"input '{port}' has width {w} but the policy expects {want}")
        return {"action": self.n_act, "obs": self.n_obs}

    # -- parameter layout, shared with the trainer and the environment --------------------
    def layout(self) -> dict[str, slice]:
        """Where the trainer writes in this block's parameter vector and reads its discrete state."""
        ns = len(self.policy.layer_sizes)
        ext0 = _P_HEAD + ns
        noise0 = ext0 + self.n_act
        pol0 = noise0 + self.n_rec * self.n_act
        n, rows = self.n_err, self.n_rec * self.row_length
        return {"mode": slice(_P_MODE, _P_MODE + 1), "repeat": slice(_P_REPEAT, _P_REPEAT + 1),
                "random_rows": slice(_P_RANDOM_ROWS, _P_RANDOM_ROWS + 1),
                "obs_clip": slice(_P_OBS_CLIP, _P_OBS_CLIP + 1),
                "external": slice(ext0, noise0), "noise": slice(noise0, pol0),
                "policy": slice(pol0, pol0 + packed_length(self.policy.layer_sizes)),
                "count": slice(n, n + 1), "record": slice(n + 1, n + 1 + rows)}

    def pack(self):
        sizes = np.asarray(self.policy.layer_sizes, dtype=float)
        head = [sample_period(self), float(self.values["integral_limit"]), float(AGENT_MODES.index(self.values["mode"])),
                float(self.n_rec), float(self.values["n_extra"]), float(self.values["hold"] == "level"),
                float(self.action_repeat), 0.0, self.obs_clip, float(sizes.size)]
        return np.concatenate([head, sizes, np.zeros(self.n_act), np.zeros(self.n_rec * self.n_act),
                               pack(self.policy)])

    # p = [T, limit, mode, C, k, has_hold, R, random_rows, obs_clip, L+1, sizes[L+1], a_ext[m], noise[C·m],
    #      policy vector]
    # z = [I[n], count, record[C·row], phase, reward_sum, held_action[m], clipped_obs[2n+k], scratch]
    # u = [e[n], extra[k], (hold), (reward)];  y = [action[m], obs[2n+k]]
    @staticmethod
    def output(t, x, z, u, p, y):
        k = int(p[_P_N_EXTRA])
        ns = int(p[_P_N_SIZES])
        d = int(p[_P_HEAD])                 # sizes[0]: the observation's length
        m = y.size - d
        n = (d - k) // 2
        held = p[_P_HAS_HOLD] != 0.0 and u[n + k] > 0.5
        for j in range(n):
            y[m + j] = u[j]
            y[m + n + j] = 0.0 if held else z[j]
        for j in range(k):
            y[m + 2 * n + j] = u[n + j]
        if held:
            for j in range(m):
                y[j] = 0.0
            return
        c = int(p[_P_ROWS])
        ext0 = _P_HEAD + ns
        noise0 = ext0 + m
        pol0 = noise0 + c * m
        scale0 = pol0 + 1 + 2 * d
        offset0 = scale0 + m
        zr = n + 1 + c * (d + m + 2)       # phase, reward sum, held action, clipped observation, scratch
        if z[zr] > 0.0:                     # between two decisions: the decision's action, held
            for j in range(m):
                y[j] = z[zr + 2 + j]
            return
        mode = p[_P_MODE]
        row = int(z[n])
        if mode == 2.0:
            for j in range(m):
                a = p[ext0 + j]
                if a > 1.0:
                    a = 1.0
                elif a < -1.0:
                    a = -1.0
                y[j] = p[offset0 + j] + p[scale0 + j] * a
        elif mode == 1.0 and row < c and row < p[_P_RANDOM_ROWS]:
            for j in range(m):              # the warm-up: the noise row is the action
                a = p[noise0 + row * m + j]
                if a > 1.0:
                    a = 1.0
                elif a < -1.0:
                    a = -1.0
                y[j] = p[offset0 + j] + p[scale0 + j] * a
        else:
            clip = p[_P_OBS_CLIP]
            zo = zr + 2 + m
            if clip > 0.0:
                for j in range(d):          # as clip_observation: mean ± clip·std in raw units
                    s = p[pol0 + 1 + d + j]
                    if not s > STD_FLOOR:
                        s = STD_FLOOR
                    lo = p[pol0 + 1 + j] - clip * s
                    hi = p[pol0 + 1 + j] + clip * s
                    v = y[m + j]
                    if v < lo:
                        v = lo
                    if v > hi:
                        v = hi
                    z[zo + j] = v
                mlp_forward(p[pol0:], p[_P_HEAD:_P_HEAD + ns], z[zo:zo + d], y[:m], z[zo + d:])
            else:
                mlp_forward(p[pol0:], p[_P_HEAD:_P_HEAD + ns], y[m:], y[:m], z[zo + d:])
            if mode == 1.0 and row < c:
                for j in range(m):
                    a = (y[j] - p[offset0 + j]) / p[scale0 + j] + p[noise0 + row * m + j]
                    if a > 1.0:
                        a = 1.0
                    elif a < -1.0:
                        a = -1.0
                    y[j] = p[offset0 + j] + p[scale0 + j] * a
        for j in range(m):
            z[zr + 2 + j] = y[j]

    @staticmethod
    def update(t, x, z, u, p, y):
        k = int(p[_P_N_EXTRA])
        ns = int(p[_P_N_SIZES])
        d = int(p[_P_HEAD])
        m = y.size - d
        n = (d - k) // 2
        has_hold = p[_P_HAS_HOLD] != 0.0
        held = has_hold and u[n + k] > 0.5
        c = int(p[_P_ROWS])
        repeat = p[_P_REPEAT]
        zr = n + 1 + c * (d + m + 2)
        decision = held or z[zr] == 0.0     # a hit that ends a decision's window (or a held hit)
        if c > 0:
            r_in = u[n + k + (1 if has_hold else 0)]
            if decision:
                row = int(z[n])
                if row < c:
                    pol0 = _P_HEAD + ns + m + c * m
                    scale0 = pol0 + 1 + 2 * d
                    offset0 = scale0 + m
                    r0 = n + 1 + row * (d + m + 2)
                    for j in range(d):
                        z[r0 + j] = y[m + j]
                    for j in range(m):
                        z[r0 + d + j] = 0.0 if held else (y[j] - p[offset0 + j]) / p[scale0 + j]
                    # the mean reward over the window (r itself at one period per decision)
                    z[r0 + d + m] = r_in if repeat == 1.0 else (z[zr + 1] + r_in) / repeat
                    z[r0 + d + m + 1] = 0.0 if held else 1.0
                    z[n] = row + 1
                z[zr + 1] = 0.0
            else:
                z[zr + 1] += r_in
        if held:
            z[zr] = 0.0
        else:
            phase = z[zr] + 1.0
            z[zr] = 0.0 if phase >= repeat else phase
        lim = p[_P_LIMIT]
        for j in range(n):
            v = 0.0 if held else z[j] + p[_P_PERIOD] * u[j]
            if v > lim:
                v = lim
            elif v < -lim:
                v = -lim
            z[j] = v


def agent_views(sim, path: str) -> dict[str, np.ndarray]:
    """Live views of the parts of a compiled DRLAgent that a trainer or an environment writes and
    reads (``DRLAgent.layout``): in the parameter array ``mode`` (1), ``repeat`` (1, agent periods
    per decision), ``random_rows`` (1), ``obs_clip`` (1), ``external`` (m), ``noise`` (C, m) and
    ``policy`` (the packed policy vector); in the discrete state ``count`` (1) and ``record``
    (C, row)."""
    node = sim._by_path[path]
    block = node.block
    lay = block.layout()
    p = sim.p[slice(*node.p_slice)]
    z = sim.z[slice(*node.z_slice)]
    return {"mode": p[lay["mode"]], "repeat": p[lay["repeat"]], "random_rows": p[lay["random_rows"]],
            "obs_clip": p[lay["obs_clip"]], "external": p[lay["external"]],
            "noise": p[lay["noise"]].reshape(block.n_rec, block.n_act), "policy": p[lay["policy"]],
            "count": z[lay["count"]], "record": z[lay["record"]].reshape(block.n_rec, block.row_length)}


@register
class Reward(Block):
    """The DRL reward: shaped (the study's equations (4) and (5)) or unified (fixed weights).

    Equations: with ê = clip(e_udc/udc_scale_v) and ê_j = clip(e_i[j]/i_scale_a), each clipped
    to ±error_clip (so that a lost link costs a bounded amount per step),
    r = −(Q1·ê² + Σ_j Q_j·ê_j²). Unified (``shaped: false``): Q1 = q_udc, Q_j = q_i. Shaped:
    Q1 = log_1.6229(x + 1) + 8, Q_j = (12 − Q1)/2 with x = min(|e_udc|/x_scale_v, 1.6229⁴ − 1)
    (``controllers/runtime/reward.py``). The weights sum to 12 in both defaults.
    """

    type_name = "controllers.Reward"
    params = {
        "shaped": Param("bool", True, doc="true: the shaped reward; false: the unified one (fixed weights)"),
        "udc_scale_v": Param("float", 100.0, min=1e-12, unit="V", doc="voltage error that counts as 1"),
        "i_scale_a": Param("float", 100.0, min=1e-12, unit="A", doc="current error that counts as 1"),
        "x_scale_v": Param("float", 10.0, min=1e-12, unit="V", doc="voltage error per unit of x (shaped)"),
        "error_clip": Param("float", 3.0, min=0.0, doc="each normalised error is clipped to ±error_clip"),
        "q_udc": Param("float", 8.0, min=0.0, doc="unified weight of the voltage error"),
        "q_i": Param("float", 2.0, min=0.0, doc="unified weight of each current error"),
    }
    inputs = {
        "e_udc": In(width=1, doc="DC-link voltage error U_dc* − u_dc, V"),
        "e_i": In(doc="current errors (the q-axis currents' i* − i), A"),
    }
    outputs = {"r": Out(width=1, doc="the reward")}
    sample_time = INHERITED

    def max_abs_reward(self, n_currents: int) -> float:
        """The bound of |r| for ``n_currents`` current errors (the width of ``e_i``): every
        normalised error is at most ``error_clip`` in size, so |r| <= clip² (Q1 + n·Q_i) at its
        largest. Unified: clip² (q_udc + n·q_i). Shaped: Q1 runs over [8, 12] and Q_i = (12 − Q1)/2,
        so Q1 + n·Q_i = 6n + (1 − n/2) Q1 is largest at an end: clip² max(8 + 2n, 12) (108 for
        the dual rectifier's two currents and the single one's one, at clip 3, where the block
        reaches it; with three or more currents it is a bound the block does not reach, since
        Q1 = 8 only at zero voltage error)."""
        v = self.values
        c2 = float(v["error_clip"]) ** 2
        if v["shaped"]:
            return c2 * max(shaped_weight_sum(Q1_AT_ZERO, n_currents), shaped_weight_sum(Q_TOTAL, n_currents))
        return c2 * (float(v["q_udc"]) + n_currents * float(v["q_i"]))

    def pack(self):
        v = self.values
        return np.array([float(v["shaped"]), v["udc_scale_v"], v["i_scale_a"], v["x_scale_v"],
                         v["q_udc"], v["q_i"], v["error_clip"]], dtype=float)

    # p = [shaped, udc_scale, i_scale, x_scale, q_udc, q_i, clip]; u = [e_udc, e_i[q]]
    @staticmethod
    def output(t, x, z, u, p, y):
        if p[0] != 0.0:
            q1, q2, q3 = shaped_weights(u[0], p[3])
            qi = q2
        else:
            q1 = p[4]
            qi = p[5]
        c = p[6]
        ev = min(max(u[0] / p[1], -c), c)
        acc = q1 * ev * ev
        for j in range(1, u.size):
            ei = min(max(u[j] / p[2], -c), c)
            acc += qi * ei * ei
        y[0] = -acc

