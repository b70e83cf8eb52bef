#!/usr/bin/env python
"""Benchmark: a 50-block chain of continuous and discrete blocks at two rates, ode4.

The diagram is generated here and written to benchmarks/diagrams/chain50.yaml (regenerated on
every run):

  src (sources.Sine, continuous)
  8 continuous groups:  continuous.TransferFunction 1/(tau s + 1) -> math.Gain -> math.Sum (+ src)
  4 discrete groups:    ZeroOrderHold (dt) -> discrete.TransferFunction 0.2/(z - 0.8) -> math.Gain
                        -> ZeroOrderHold (10 dt) -> [discrete.TransferFunction 0.5/(z - 0.5) |
                        discrete.UnitDelay] (10 dt) -> math.Sum (slow + fast, base rate)
  lag_out (continuous.TransferFunction 1/(0.05 s + 1) of the last discrete signal)

i.e. 1 + 8*3 + 4*6 + 1 = 50 blocks, 9 continuous states, a base rate dt = 1 ms and a 10 ms rate.

Contenders (interleaved, best and median of --reps rounds), all logging 5 signals every step:
  * blocksim ``sim.run`` (log in memory, HDF5 log, no log) and the raw ``sim.module.chunk``;
  * a hand-fused numba loop of the same equations (written by hand: loops over the groups,
    states in small arrays, the same ode4 stage evaluation: major outputs at t, discrete
    updates, four stages with the continuous outputs re-evaluated at t+h/2, t+h/2, t+h);
  * the same equations emitted as one straight-line numba loop (scalar locals, literal
    constants): what an ideal code generator could produce.
Outputs are checked against blocksim first (tolerance 1e-9).
Run: ``.venv/bin/python benchmarks/bench_chain.py [--reps 7] [--steps 100000]``.
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time

import numpy as np
import numba

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _bench import Contender, blocksim_contenders, interleave, machine_line, rate_table, ratio_line  # noqa: E402

import blocksim  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
DIAGRAM = os.path.join(HERE, "diagrams", "chain50.yaml")

DT = 1e-3
SLOW = 10                     # the slow rate: every 10 base steps
NC, ND = 8, 4                 # continuous and discrete groups
AMP, FREQ, PHASE, BIAS = 1.0, 0.5, 0.0, 0.0
TAU = [0.02 + 0.005 * i for i in range(NC)]              # continuous lags, seconds
CK = [0.8] * NC                                          # continuous-section gains
CSIGN = [1.0 if i % 2 == 0 else -1.0 for i in range(NC)]  # Sum "++" / "+-" (second input: src)
DB1, DA1 = 0.2, -0.8          # fast discrete TF 0.2 / (z - 0.8)
DK = 0.5                      # discrete-section gains
SB1, SA1 = 0.5, -0.5          # slow discrete TF 0.5 / (z - 0.5) (even groups; odd: UnitDelay)
TAU_OUT = 0.05
LOGGED = ["src.y", f"c{NC}_sum.y", "d1_zs.y", f"d{ND}_sum.y", "lag_out.y"]


# -- the diagram ---------------------------------------------------------------------------

def chain_blocks() -> list[dict]:
    """The chain as a list of blocks: name, type, params, inputs (port -> source block),
    sample_time (None: default/inherited) and rate ('cont', 'fast', 'slow'), in order."""
    B = [dict(name="src", type="sources.Sine", rate="cont", inputs={},
              params=dict(amplitude=AMP, frequency_hz=FREQ, phase_rad=PHASE, bias=BIAS))]
    prev = "src"
    for i in range(NC):
        g = f"c{i + 1}"
        B += [dict(name=f"{g}_tf", type="continuous.TransferFunction", rate="cont", inputs={"u": prev},
                   params=dict(num=[1.0], den=[TAU[i], 1.0])),
              dict(name=f"{g}_k", type="math.Gain", rate="cont", inputs={"u": f"{g}_tf"}, params=dict(k=CK[i])),
              dict(name=f"{g}_sum", type="math.Sum", rate="cont", inputs={"u1": f"{g}_k", "u2": "src"},
                   params=dict(signs="++" if CSIGN[i] > 0 else "+-"))]
        prev = f"{g}_sum"
    for j in range(ND):
        g = f"d{j + 1}"
        slow_tf = j % 2 == 0
        B += [dict(name=f"{g}_zf", type="discrete.ZeroOrderHold", rate="fast", inputs={"u": prev}, params={},
                   sample_time=DT),
              dict(name=f"{g}_tf", type="discrete.TransferFunction", rate="fast", inputs={"u": f"{g}_zf"},
                   params=dict(num=[DB1], den=[1.0, DA1])),
              dict(name=f"{g}_k", type="math.Gain", rate="fast", inputs={"u": f"{g}_tf"}, params=dict(k=DK)),
              dict(name=f"{g}_zs", type="discrete.ZeroOrderHold", rate="slow", inputs={"u": f"{g}_k"}, params={},
                   sample_time=SLOW * DT),
              (dict(name=f"{g}_s", type="discrete.TransferFunction", rate="slow", inputs={"u": f"{g}_zs"},
                    params=dict(num=[SB1], den=[1.0, SA1])) if slow_tf else
               dict(name=f"{g}_s", type="discrete.UnitDelay", rate="slow", inputs={"u": f"{g}_zs"}, params={})),
              dict(name=f"{g}_sum", type="math.Sum", rate="fast", inputs={"u1": f"{g}_s", "u2": f"{g}_k"},
                   params=dict(signs="++"))]
        prev = f"{g}_sum"
    B.append(dict(name="lag_out", type="continuous.TransferFunction", rate="cont", inputs={"u": prev},
                  params=dict(num=[1.0], den=[TAU_OUT, 1.0])))
    return B


def _yaml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    return repr(float(v))


def chain_yaml(blocks: list[dict], stop_time: float) -> str:
    lines = ["# Generated by benchmarks/bench_chain.py (regenerated on every run): do not edit.",
             "blocksim: 1", f"name: chain{len(blocks)}",
             f"solver: {{method: ode4, dt: {DT!r}, stop_time: {stop_time!r}}}", "blocks:"]
    for b in blocks:
        params = ", ".join(f"{k}: {_yaml_value(v)}" for k, v in b["params"].items())
        st = f", sample_time: {b['sample_time']!r}" if b.get("sample_time") is not None else ""
        lines.append(f"  {b['name']}: {{type: {b['type']}, params: {{{params}}}{st}}}")
    lines.append("connections:")
    for b in blocks:
        for port, src in b["inputs"].items():
            lines.append(f"  - {src}.y -> {b['name']}.{port}")
    lines.append(f"log: {{signals: [{', '.join(LOGGED)}]}}")
    return "\n".join(lines) + "\n"


# -- the hand-fused loop ---------------------------------------------------------------------
# Normalised coefficients as blocksim computes them (den / den[0]): y = c x, dx = u - a x.
C_C = np.array([1.0 / t for t in TAU])
C_A = np.array([1.0 / t for t in TAU])
C_K = np.array(CK)
C_SIGN = np.array(CSIGN)
C_OUT = 1.0 / TAU_OUT
A_OUT = 1.0 / TAU_OUT


@numba.njit(error_model="numpy")
def _cont_outputs(t, x, cs):
    """Outputs of the continuous section at time t; cs[i] is group i's Sum output. Returns
    (src, out.y)."""
    src = AMP * math.sin(2.0 * math.pi * FREQ * t + PHASE) + BIAS
    for i in range(NC):
        cs[i] = C_K[i] * (C_C[i] * x[i]) + C_SIGN[i] * src
    return src, C_OUT * x[NC]


@numba.njit(error_model="numpy")
def _derivs(x, src, cs, u_out, dx):
    dx[0] = src - C_A[0] * x[0]
    for i in range(1, NC):
        dx[i] = cs[i - 1] - C_A[i] * x[i]
    dx[NC] = u_out - A_OUT * x[NC]


@numba.njit(error_model="numpy")
def fused_hand(n, dt, log):
    nx = NC + 1
    x = np.zeros(nx)
    x0 = np.empty(nx)
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    cs = np.zeros(NC)
    zd = np.zeros(ND)          # fast discrete TF states
    zsl = np.zeros(ND)         # slow TF / UnitDelay states
    zf = np.zeros(ND)          # fast ZOH outputs
    dy = np.zeros(ND)          # fast TF outputs
    zs = np.zeros(ND)          # slow ZOH outputs (held)
    ds = np.zeros(ND)          # slow block outputs (held)
    dsum = np.zeros(ND)
    h = 0.5 * dt
    c = 0
    for k in range(n):
        t0 = k * dt
        t1 = (k + 1) * dt
        hit = c == 0
        # major step: every output at t0 (slow blocks only at their hits)
        src, yout = _cont_outputs(t0, x, cs)
        prev = cs[NC - 1]
        for j in range(ND):
            zf[j] = prev
            dy[j] = zd[j]
            dk = DK * dy[j]
            if hit:
                zs[j] = dk
                ds[j] = zsl[j]
            dsum[j] = ds[j] + dk
            prev = dsum[j]
        log[k, 0] = t0
        log[k, 1] = src
        log[k, 2] = cs[NC - 1]
        log[k, 3] = zs[0]
        log[k, 4] = dsum[ND - 1]
        log[k, 5] = yout
        # discrete updates
        for j in range(ND):
            zd[j] = DB1 * zf[j] - DA1 * dy[j]
        if hit:
            for j in range(ND):
                if j % 2 == 0:
                    zsl[j] = SB1 * zs[j] - SA1 * zsl[j]
                else:
                    zsl[j] = zs[j]
        # ode4: the continuous outputs re-evaluated at each stage, discrete ones held
        u_out = dsum[ND - 1]
        _derivs(x, src, cs, u_out, k1)
        for i in range(nx):
            x0[i] = x[i]
            x[i] = x0[i] + h * k1[i]
        src, yout = _cont_outputs(t0 + h, x, cs)
        _derivs(x, src, cs, u_out, k2)
        for i in range(nx):
            x[i] = x0[i] + h * k2[i]
        src, yout = _cont_outputs(t0 + h, x, cs)
        _derivs(x, src, cs, u_out, k3)
        for i in range(nx):
            x[i] = x0[i] + dt * k3[i]
        src, yout = _cont_outputs(t1, x, cs)
        _derivs(x, src, cs, u_out, k4)
        for i in range(nx):
            x[i] = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        c += 1
        if c == SLOW:
            c = 0
    return n


# -- the same equations as one straight-line loop (emitted from the block list) -------------

def emit_straight_line(blocks: list[dict]) -> str:
    """Python source of ``fused_flat(n, dt, log)``: every signal and state a scalar local,
    every coefficient a literal."""
    by = {b["name"]: b for b in blocks}
    cont_x = [b["name"] for b in blocks if b["type"] == "continuous.TransferFunction"]

    def u(b, port="u"):
        return f"y_{b['inputs'][port]}"

    def output(b) -> list[str]:
        n, p, T = b["name"], b["params"], b["type"]
        if T == "sources.Sine":
            return [f"y_{n} = {p['amplitude']!r} * math.sin(2.0 * math.pi * {p['frequency_hz']!r} * t + "
                    f"{p['phase_rad']!r}) + {p['bias']!r}"]
        if T == "continuous.TransferFunction":
            return [f"y_{n} = {1.0 / p['den'][0]!r} * x_{n}"]
        if T == "math.Gain":
            return [f"y_{n} = {p['k']!r} * {u(b)}"]
        if T == "math.Sum":
            op = "+" if p["signs"][1] == "+" else "-"
            return [f"y_{n} = {u(b, 'u1')} {op} {u(b, 'u2')}"]
        if T == "discrete.ZeroOrderHold":
            return [f"y_{n} = {u(b)}"]
        if T in ("discrete.TransferFunction", "discrete.UnitDelay"):
            return [f"y_{n} = z_{n}"]
        raise ValueError(T)

    def update(b) -> list[str]:
        n, p, T = b["name"], b["params"], b["type"]
        if T == "discrete.TransferFunction":
            return [f"z_{n} = {p['num'][0] / p['den'][0]!r} * {u(b)} - {p['den'][1] / p['den'][0]!r} * y_{n}"]
        if T == "discrete.UnitDelay":
            return [f"z_{n} = {u(b)}"]
        return []

    def guard(b, lines, ind):
        if b["rate"] == "slow" and lines:
            return [f"{ind}if hit:"] + [f"{ind}    {s}" for s in lines]
        return [f"{ind}{s}" for s in lines]

    def derivs(stage, ind):
        out = []
        for n in cont_x:
            tau = by[n]["params"]["den"][0]
            out.append(f"{ind}k{stage}_{n} = {u(by[n])} - {1.0 / tau!r} * x_{n}")
        return out

    def minor(ind):
        return [f"{ind}{s}" for b in blocks if b["rate"] == "cont" for s in output(b)]

    ind = "        "
    L = ["def fused_flat(n, dt, log):"]
    L += [f"    y_{b['name']} = 0.0" for b in blocks]
    L += [f"    x_{n} = 0.0" for n in cont_x]
    L += [f"    z_{b['name']} = 0.0" for b in blocks if b["type"] in ("discrete.TransferFunction",
                                                                      "discrete.UnitDelay")]
    L += ["    h = 0.5 * dt", "    c = 0", "    for k in range(n):", f"{ind}t0 = k * dt", f"{ind}t1 = (k + 1) * dt",
          f"{ind}t = t0", f"{ind}hit = c == 0"]
    for b in blocks:
        L += guard(b, output(b), ind)
    L.append(f"{ind}log[k, 0] = t")
    for i, s in enumerate(LOGGED):
        L.append(f"{ind}log[k, {i + 1}] = y_{s.split('.')[0]}")
    for b in blocks:
        L += guard(b, update(b), ind)
    L += derivs(1, ind)
    L += [f"{ind}x0_{n} = x_{n}" for n in cont_x] + [f"{ind}x_{n} = x0_{n} + h * k1_{n}" for n in cont_x]
    L += [f"{ind}t = t0 + h"] + minor(ind) + derivs(2, ind)
    L += [f"{ind}x_{n} = x0_{n} + h * k2_{n}" for n in cont_x]
    L += minor(ind) + derivs(3, ind)
    L += [f"{ind}x_{n} = x0_{n} + dt * k3_{n}" for n in cont_x]
    L += [f"{ind}t = t1"] + minor(ind) + derivs(4, ind)
    L += [f"{ind}x_{n} = x0_{n} + dt / 6.0 * (k1_{n} + 2.0 * k2_{n} + 2.0 * k3_{n} + k4_{n})" for n in cont_x]
    L += [f"{ind}c += 1", f"{ind}if c == {SLOW}:", f"{ind}    c = 0", "    return n"]
    return "\n".join(L) + "\n"


def compile_straight_line(blocks):
    src = emit_straight_line(blocks)
    ns: dict = {"math": math}
    exec(compile(src, "<fused_flat>", "exec"), ns)
    return numba.njit(error_model="numpy")(ns["fused_flat"]), src


# -- main ------------------------------------------------------------------------------------

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--reps", type=int, default=7, help="timed rounds per contender (default 7)")
    ap.add_argument("--steps", type=int, default=100_000, help="base steps per run (default 100000)")
    args = ap.parse_args()
    n_steps = args.steps
    n = n_steps + 1
    stop = n_steps * DT

    print(machine_line())
    blocks = chain_blocks()
    os.makedirs(os.path.dirname(DIAGRAM), exist_ok=True)
    with open(DIAGRAM, "w", encoding="utf-8") as fh:
        fh.write(chain_yaml(blocks, stop))
    t0 = time.perf_counter()
    sim = blocksim.load(DIAGRAM).compile()
    t_compile = time.perf_counter() - t0
    L = sim.layout
    rates = {}
    for node in L.nodes:
        rates[node.rate.describe(L.dt)] = rates.get(node.rate.describe(L.dt), 0) + 1
    print(f"diagram: {os.path.relpath(DIAGRAM)} (regenerated): {len(L.nodes)} blocks, {L.n_x} continuous states, "
          f"{L.n_z} discrete states, solver {L.method}, dt = {L.dt:g} s; rates: "
          + ", ".join(f"{k}: {v}" for k, v in sorted(rates.items())))
    print(f"blocksim load + compile: {t_compile:.2f} s (schedule {sim.digest}; minutes when the caches are cold, "
          "see bench_compile.py)")
    flat, flat_src = compile_straight_line(blocks)

    # -- equality check ------------------------------------------------------------------------
    ref = sim.run(stop_time=stop, log=None)
    want = np.column_stack([ref.time] + [ref[s] for s in LOGGED])
    scale = float(np.max(np.abs(want[:, 1:])))
    ok = True
    lg_hand = np.zeros((n, 1 + len(LOGGED)))
    lg_flat = np.zeros((n, 1 + len(LOGGED)))
    for name, fn, lg in (("hand-fused loop", fused_hand, lg_hand), ("straight-line loop", flat, lg_flat)):
        fn(n, DT, lg)
        d = float(np.max(np.abs(lg - want)))
        ok &= d <= 1e-9
        print(f"check: {name} vs blocksim run, {n} steps, {len(LOGGED)} signals (max |signal| {scale:.3g}): "
              f"max |diff| = {d:.3g} (tolerance 1e-9): {'OK' if d <= 1e-9 else 'MISMATCH'}")
    if not ok:
        print("a fused loop does not reproduce blocksim's outputs: its timings are not comparable")

    # -- timing ----------------------------------------------------------------------------------
    tmp = tempfile.mkdtemp(prefix="bench_chain_")
    h5 = os.path.join(tmp, "chain.h5")
    cs = [
        *blocksim_contenders(sim, stop, n, h5),
        Contender("hand-fused numba loop", lambda: fused_hand(n, DT, lg_hand), n),
        Contender("straight-line fused loop", lambda: flat(n, DT, lg_flat), n),
    ]
    interleave(cs, args.reps)
    print()
    print(rate_table(cs, f"chain50, {n} steps ({stop:g} s simulated, ode4), {args.reps} interleaved rounds:"))
    hand, fl = cs[4], cs[5]
    print("ratios (speed of blocksim over the hand-fused loop):")
    for c in cs[:4]:
        print(ratio_line(c, hand, goal=0.5, label=f"{c.name} / hand-fused"))
    print("ratios (speed of blocksim over the straight-line fused loop):")
    for c in cs[:4]:
        print(ratio_line(c, fl, goal=0.5, label=f"{c.name} / straight-line"))
    print(ratio_line(hand, fl, label="hand-fused / straight-line"))
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
