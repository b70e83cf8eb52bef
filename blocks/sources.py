"""Source blocks: constant, step, ramp, sine, clock, piecewise-linear profile, seeded random noise."""
from __future__ import annotations

import math

import numpy as np

from blocksim.block import CONSTANT, CONTINUOUS, INHERITED, Block, Out, Param, ParamError
from blocksim.registry import register

_MASK64 = (1 << 64) - 1
_SEED_MASK = (1 << 52) - 1   # stored seeds stay exact in a float64


@register
class Constant(Block):
    """Constant value (a scalar or a vector).

    Equations: y = value.
    """

    type_name = "sources.Constant"
    params = {"value": Param("vector", 1.0, doc="the output value, scalar or vector")}
    outputs = {"y": Out(width=1, doc="the constant, len(value) elements")}
    sample_time = CONSTANT

    def configure(self, in_widths):
        n = self.values["value"].size
        if n == 0:
            raise ParamError("parameter 'value' must have at least one element")
        return {"y": n}

    def pack(self):
        return np.asarray(self.values["value"], dtype=float).copy()

    @staticmethod
    def output(t, x, z, u, p, y):
        for i in range(y.size):
            y[i] = p[i]


@register
class Step(Block):
    """Step from ``initial`` to ``final`` at ``step_time``.

    Equations: y = initial for t < step_time, y = final for t >= step_time.
    """

    type_name = "sources.Step"
    params = {"step_time": Param("float", 1.0, unit="s", doc="time of the step"),
              "initial": Param("float", 0.0, doc="value before the step"),
              "final": Param("float", 1.0, doc="value from the step on")}
    outputs = {"y": Out(width=1, doc="the step signal")}
    sample_time = CONTINUOUS

    @staticmethod
    def output(t, x, z, u, p, y):
        if t >= p[0]:
            y[0] = p[2]
        else:
            y[0] = p[1]


@register
class Ramp(Block):
    """Ramp of constant slope starting at ``start_time``.

    Equations: y = initial_output for t < start_time,
    y = initial_output + slope · (t − start_time) for t >= start_time.
    """

    type_name = "sources.Ramp"
    params = {"slope": Param("float", 1.0, unit="1/s", doc="rate of change after start_time"),
              "start_time": Param("float", 0.0, unit="s", doc="time the ramp starts"),
              "initial_output": Param("float", 0.0, doc="value before and at start_time")}
    outputs = {"y": Out(width=1, doc="the ramp signal")}
    sample_time = CONTINUOUS

    @staticmethod
    def output(t, x, z, u, p, y):
        if t >= p[1]:
            y[0] = p[2] + p[0] * (t - p[1])
        else:
            y[0] = p[2]


@register
class Sine(Block):
    """Sine wave with amplitude, frequency in hertz, phase and bias.

    Equations: y = amplitude · sin(2π · frequency_hz · t + phase_rad) + bias.
    """

    type_name = "sources.Sine"
    params = {"amplitude": Param("float", 1.0, doc="peak amplitude"),
              "frequency_hz": Param("float", 1.0, unit="Hz", doc="frequency"),
              "phase_rad": Param("float", 0.0, unit="rad", doc="phase at t = 0"),
              "bias": Param("float", 0.0, doc="offset added to the wave")}
    outputs = {"y": Out(width=1, doc="the sine wave")}
    sample_time = CONTINUOUS

    @staticmethod
    def output(t, x, z, u, p, y):
        y[0] = p[0] * math.sin(2.0 * math.pi * p[1] * t + p[2]) + p[3]


@register
class Clock(Block):
    """Simulation time.

    Equations: y = t.
    """

    type_name = "sources.Clock"
    outputs = {"y": Out(width=1, unit="s", doc="the current time")}
    sample_time = CONTINUOUS

    @staticmethod
    def output(t, x, z, u, p, y):
        y[0] = t


@register
class PiecewiseLinear(Block):
    """Time profile interpolated linearly between breakpoints (a "repeating sequence" without repeat).

    Equations: with breakpoints (t_k, v_k), t_0 <= t_1 <= … <= t_{n-1}:
    y = v_0 for t <= t_0, y = v_{n-1} for t >= t_{n-1}, and
    y = v_k + (v_{k+1} − v_k) · (t − t_k) / (t_{k+1} − t_k) for t_k <= t < t_{k+1}.
    A repeated time (t_k = t_{k+1}) makes a jump; at that instant the later value holds
    (the profile is right-continuous).
    """

    type_name = "sources.PiecewiseLinear"
    params = {"times": Param("vector", [0.0, 1.0], unit="s", table=True, doc="breakpoint times, non-decreasing"),
              "values": Param("vector", [0.0, 1.0], table=True, doc="value at each breakpoint time")}
    outputs = {"y": Out(width=1, doc="the profile value at t")}
    sample_time = CONTINUOUS

    def __init__(self, name, values):
        super().__init__(name, values)
        self._check()

    def _check(self):
        times, vals = self.values["times"], self.values["values"]
        if times.size == 0:
            raise ParamError("parameter 'times' must have at least one element")
        if times.size != vals.size:
            raise ParamError(f"parameters 'times' ({times.size} elements) and 'values' ({vals.size} elements) "
                             "must have the same length")
        if not np.all(np.isfinite(times)):
            raise ParamError("parameter 'times' must be finite")
        bad = np.nonzero(np.diff(times) < 0)[0]
        if bad.size:
            k = int(bad[0])
            raise ParamError(f"parameter 'times' must be non-decreasing: times[{k + 1}] = {times[k + 1]:g} "
                             f"< times[{k}] = {times[k]:g}")

    def pack(self):
        self._check()
        times = self.values["times"]
        return np.concatenate([[float(times.size)], times, self.values["values"]]).astype(float)

    # p = [n, times[n], values[n]] (then the table capacity's padding)
    @staticmethod
    def output(t, x, z, u, p, y):
        n = int(p[0])
        ov = 1 + n
        if t < p[1]:
            y[0] = p[ov]
            return
        if t >= p[n]:
            y[0] = p[ov + n - 1]
            return
        # largest k with times[k] <= t (so k < n - 1 and times[k] <= t < times[k + 1])
        lo = 0
        hi = n - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if p[1 + mid] <= t:
                lo = mid
            else:
                hi = mid
        t0 = p[1 + lo]
        t1 = p[2 + lo]
        v0 = p[ov + lo]
        v1 = p[ov + lo + 1]
        y[0] = v0 + (v1 - v0) * (t - t0) / (t1 - t0)


def _splitmix64(x: int) -> int:
    """One splitmix64 step on a Python int (the same mix the kernel does in uint64)."""
    x = (x + 0x9E3779B97F4A7C15) & _MASK64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK64
    return x ^ (x >> 31)


@register
class Random(Block):
    """Seeded random noise, uniform or Gaussian, reproducible sample by sample.

    Equations: the k-th 64-bit value of the stream is
    h_k = splitmix64(s + (k + 1) · 0x9E3779B97F4A7C15) (the k-th output of a splitmix64
    generator seeded with s), and U_k = (h_k >> 11) · 2⁻⁵³ ∈ [0, 1).
    At hit number c (c = 0, 1, …), element i uses stream index m = c · width + i:
    uniform: y_i = min + (max − min) · U_m;
    gaussian (Box–Muller): y_i = mean + std · √(−2 ln(1 − U_{2m})) · cos(2π U_{2m+1}).
    The seed s mixes the run seed (itself mixed with the block name by the engine) with the
    block's ``seed`` parameter; z = [s, c], so every output is a pure function of (s, c):
    snapshots and batch runs reproduce exactly.
    """

    type_name = "sources.Random"
    params = {"distribution": Param("choice", "uniform", choices=("uniform", "gaussian"),
                                    doc="'uniform' on [min, max) or 'gaussian' N(mean, std²)"),
              "min": Param("float", -1.0, doc="uniform: lower bound"),
              "max": Param("float", 1.0, doc="uniform: upper bound"),
              "mean": Param("float", 0.0, doc="gaussian: mean"),
              "std": Param("float", 1.0, min=0.0, doc="gaussian: standard deviation"),
              "width": Param("int", 1, min=1, structural=True, doc="signal width"),
              "seed": Param("int", 0, doc="block seed, mixed with the run seed")}
    outputs = {"y": Out(width=1, doc="``width`` elements: one independent sample per element at each hit")}
    sample_time = INHERITED
    discrete_states = True

    def __init__(self, name, values):
        super().__init__(name, values)
        self.n_z = 2
        if self.values["min"] > self.values["max"]:
            raise ParamError(f"parameter 'min' = {self.values['min']:g} must be <= 'max' = {self.values['max']:g}")

    def configure(self, in_widths):
        return {"y": self.values["width"]}

    def pack(self):
        v = self.values
        if v["min"] > v["max"]:
            raise ParamError(f"parameter 'min' = {v['min']:g} must be <= 'max' = {v['max']:g}")
        code = 0.0 if v["distribution"] == "uniform" else 1.0
        return np.array([code, v["min"], v["max"], v["mean"], v["std"]], dtype=float)

    def initial_z(self, seed):
        own = _splitmix64(int(self.values["seed"]) & _MASK64)
        s = _splitmix64((int(seed) & _MASK64) ^ own) & _SEED_MASK
        return np.array([float(s), 0.0])

    @staticmethod
    def output(t, x, z, u, p, y):
        golden = np.uint64(0x9E3779B97F4A7C15)
        m1 = np.uint64(0xBF58476D1CE4E5B9)
        m2 = np.uint64(0x94D049BB133111EB)
        s30 = np.uint64(30)
        s27 = np.uint64(27)
        s31 = np.uint64(31)
        s11 = np.uint64(11)
        scale = 1.0 / 9007199254740992.0  # 2**-53
        seed = np.uint64(z[0])
        n = y.size
        base = np.uint64(z[1]) * np.uint64(n)
        gauss = p[0] != 0.0
        for i in range(n):
            m = base + np.uint64(i)
            if gauss:
                k = m * np.uint64(2)
            else:
                k = m
            h = seed + (k + np.uint64(1)) * golden
            h = (h ^ (h >> s30)) * m1
            h = (h ^ (h >> s27)) * m2
            h = h ^ (h >> s31)
            u1 = np.float64(h >> s11) * scale
            if not gauss:
                y[i] = p[1] + (p[2] - p[1]) * u1
            else:
                h = seed + (k + np.uint64(2)) * golden
                h = (h ^ (h >> s30)) * m1
                h = (h ^ (h >> s27)) * m2
                h = h ^ (h >> s31)
                u2 = np.float64(h >> s11) * scale
                r = math.sqrt(-2.0 * math.log(1.0 - u1))
                y[i] = p[3] + p[4] * r * math.cos(2.0 * math.pi * u2)

    @staticmethod
    def update(t, x, z, u, p, y):
        z[1] += 1.0
