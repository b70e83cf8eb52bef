#!/usr/bin/env python
"""Benchmark: the CRH5 dual-rectifier PI diagram (diagrams/dual_rectifier_pi.yaml, scenario
stable_flat) against a hand-fused numba loop of the same equations.

What it measures, in one process:
  1. Equality first: the hand-fused loop ``fused`` (below: catenary, transformer with its
     zero-crossing clamp, two unipolar SPWM H-bridges, DC link with the 100 Hz filter and the
     braking chopper, train model, constant-power load (derated below 2800 V), SOGI-PLL (held
     while the breaker is open), neutral-section sequencer start-up, voltage loop and
     two dq current loops; the same sample rates, the same ode4 stage evaluation and the same
     arithmetic order as blocksim's kernels) is run against ``sim.run`` for --check-s seconds
     and dc.udc and the two winding currents xf.i are compared (max |diff|, tolerance 1e-9
     relative). Timings of a loop that does not reproduce the outputs would not be comparable.
  2. Timing, interleaved (best and median of --reps rounds), 10 s simulated at dt = 10 us
     (1e6 base steps): blocksim ``run`` with the log in memory (the diagram's 15 signals, 17
     columns, every 5th step), the raw compiled ``sim.module.chunk`` writing the same log into a
     preallocated buffer, ``run`` with no log, and the fused loop (dc.udc and xf.i every 5th
     step into a preallocated buffer). Printed: steps/s, ns/step, the real-time factor (RTF:
     simulated seconds per wall-clock second) and the speed ratios blocksim/fused next to the
     goal (>= 0.5).
  3. Scaling: (a) dt = 5, 10 and 20 us (the solver's dt and the PWM's sample time dt_s; the
     controllers stay at 100 us), 10 s simulated each, blocksim (log in memory and no log)
     and the fused loop (also checked against blocksim at each dt first); (b) 1, 2, 3 and 4
     bridges on the one DC link (windings of the transformer, Mux/Demux widths, current loops,
     carriers shifted by 180/n degrees, the voltage loop's n_bridges), blocksim only,
     ns/step and ns/step per bridge with a least-squares cost per added bridge.

The dt variants use ``blocksim.load(..., overrides={'dt_s': dt})`` where the diagram's
``solver: dt`` is the parameter ``dt_s`` (it is since commit f129129; before, it was a literal that
overrides could not reach); the bridge-count variants are generated as YAML text (the diagram
parsed, edited, dumped) and loaded with ``blocksim.load_string(text, base_dir='diagrams')``; the
2-bridge, 10 us text must compile to the same schedule digest as the file itself (checked).
A second check starts the DC link at 0 V, so that the diode path (pulses blocked, the bridges'
conduction state, the transformer's clamp) is compared too. Nothing asserts a timing.

Run: ``.venv/bin/python benchmarks/bench_dual_rectifier.py [--reps N]`` (default 7; about 1.5
minutes on 2 cores with a cold blocksim cache, each of the 6 schedules compiling in 8-16 s cold,
under 1 s warm; about 40 s warm).

Like for like: the fused loop writes 4 log columns, blocksim the diagram's 17 (both every 5th
step, into memory). The fused loop evaluates each block where its output is read: the train's
power output, the constant sources (speed demand, gradient, line voltage of this scenario) and
the power chain only at the controller hits, the catenary once for the two midpoint stages; the
numbers it produces are bit for bit those of blocksim, which evaluates every continuous block at
every stage.
Options: --scale-reps N (rounds of the scaling runs, default 5), --check-s S (default 1.0),
--stop S (simulated seconds, default 10), --no-scaling.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np
import numba
import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _bench import Contender, interleave, machine_line, rate_table, ratio_line  # noqa: E402

import blocksim  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIAG_DIR = os.path.join(REPO, "diagrams")
DIAGRAM = os.path.join(DIAG_DIR, "dual_rectifier_pi.yaml")
DT = 1e-5
TS_CTRL = 1e-4
DEC = 5                      # the diagram's log decimation
GOAL = 0.5

# -- parameters, as the blocks pack them (diagram parameters and block defaults) -------------
# catenary (supply.Catenary): 27.5 kV rms, 50 Hz, no neutral section
CAT_KV, CAT_F, CAT_PH = 27.5, 50.0, 0.0
# transformer (power.Transformer)
RATIO, LN, RN = 25000 / 1770, 5.4e-3, 0.15
# DC link (power.DCLink, filter on; braking chopper of 4 ohm above 4000 V)
CD, L2, C2, R2, UDC0 = 6.0e-3, 0.84e-3, 3e-3, 0.05, 3600.0
CH_ON, CH_R = 4000.0, 4.0
# SPWM (power.SPWM): 250 Hz unipolar; shifts 0 and 90 degrees as fractions of the period
FC, SHIFT_A, SHIFT_B = 250.0, 0.0 / 360.0, 90.0 / 360.0
# sequencer (supply.NeutralSectionSequencer) defaults, no section
SEQ_REF, SEQ_LOCK_EPS, SEQ_LOCK_T, SEQ_RAMP, SEQ_LOAD_RAMP = 3600.0, 0.05, 0.02, 3000.0, 0.5
RUN, RAMP_DOWN, OPEN, WAIT_LOCK, RAMP_REF, RAMP_LOAD = 0.0, 1.0, 2.0, 3.0, 4.0, 5.0
# SOGI-PLL (grid.SOGIPLL) defaults
PLL_K, PLL_KP, PLL_KI = math.sqrt(2.0), 92.0, 4232.0
PLL_W0, PLL_WMIN, PLL_WMAX, PLL_AMIN = 100.0 * math.pi, 2.0 * math.pi * 40.0, 2.0 * math.pi * 60.0, 1.0
TWO_PI = 2.0 * math.pi
# current loops (diagrams/lib/dq_current_loop.yaml): SOGI at 100 pi, PI 1.8 / 50 limited to +-1500 V
SOGI_K, SOGI_W = math.sqrt(2.0), 100 * math.pi
KP_I, KI_I, U_PI_MAX = 1.8, 50.0, 1500.0
WL = (100 * math.pi) * 5.4e-3          # omega_rad_s * ln_h (ln_ctrl_h)
# voltage loop (diagrams/lib/voltage_loop.yaml): PI 0.54 / 8.5 limited to +-533 A, 2 bridges
KP_V, KI_V, ID_MAX = 0.54, 8.5, 533.0
SHARE = 2 / 2
ED_LO, ED_HI = 100.0, 1.0e9
# load chain: RateLimiter +-2 MW/s, auxiliary 50 kW, ConstantPowerLoad udc_min 2800 V (derating)
P_RATE, P_AUX, UDC_MIN = 2.0e6, 50.0e3, 2800.0
KW_GAIN, TRAIN_GAIN = 1000 * 0, 1 - 0  # use_power_table = 0
SPEED_KMH, GRADE = 200.0, 0.0
# train (traction.TrainModel) defaults, v0 = 200 km/h; the packed vector of its pack()
_M = 500e3
TP = (_M * (1.0 + 0.08), _M * 9.81 / 1000.0, 1000.0 * 4.4, 1000.0 * 3.6 * 0.040, 1000.0 * 3.6 * 3.6 * 0.00069,
      300e3, 300e3, 5.5e6, 5.5e6, 0.92, 5.0, 0.1, 22.5, 0.0, 0.0)
TP0, TP1, TP2, TP3, TP4, TP5, TP6, TP7, TP8, TP9, TP10, TP11, TP12, TP13, TP14 = TP
V0 = 200.0 / 3.6


@numba.njit(cache=False, nogil=True, error_model="numpy", inline="always")
def _conduction(i, e, udc):
    """power._conduction: sign of i, else sign of e where |e| > udc, else 0."""
    if i > 0.0:
        return 1.0
    if i < 0.0:
        return -1.0
    if e > udc:
        return 1.0
    if e < -udc:
        return -1.0
    return 0.0


@numba.njit(cache=False, nogil=True, error_model="numpy")
def fused(n, dt, nctrl, dec, log, udc0=UDC0):
    """The dual-rectifier diagram as one numba loop: ``n`` base steps of ``dt`` from t = 0, the
    controllers every ``nctrl`` steps, a log row (t, dc.udc, xf.i[0], xf.i[1]) every ``dec``-th
    step and after the last step when it falls on one; returns the rows written. ``udc0``: the
    initial DC-link voltage (the diagram's 3600 V; lower it to exercise the diode precharge).

    One step, as blocksim runs it: outputs at t (catenary, sequencer/PLL/controllers at their
    hits, PWM, bridges, load), the log, the discrete updates, ode4 over [t, t + dt] with the
    continuous outputs (catenary, bridges, load) re-evaluated at t + dt/2 and t + dt (the bridges
    also at t itself, after their conduction state was updated), then the transformer's clamp. Blocks whose outputs reach no derivative (the train's power output, the
    constant sources) are evaluated at the controller hits only, where they are read."""
    ts = nctrl * dt                      # the controllers' period, as blocksim resolves it
    h = 0.5 * dt
    # continuous states: winding currents, DC link (udc, filter current, filter capacitor), speed
    i1 = 0.0
    i2 = 0.0
    udc = udc0
    i_f = 0.0
    uc2 = udc0
    v = V0
    # discrete states
    sq_s = WAIT_LOCK
    sq_timer = 0.0
    sq_ref = SEQ_REF
    sq_scale = 0.0
    pl_vp = 0.0
    pl_qv = 0.0
    pl_prev = 0.0
    pl_th = 0.0
    pl_int = 0.0
    sa_vp = 0.0
    sa_qv = 0.0
    sa_prev = 0.0
    sb_vp = 0.0
    sb_qv = 0.0
    sb_prev = 0.0
    iqa = 0.0
    iqb = 0.0
    ida = 0.0
    idb = 0.0
    iv = 0.0
    zr = 0.0
    # the H-bridges' mode states (conduction sign while blocked)
    za = zb = 0.0
    # held outputs of the 100 us blocks
    vcb = 1.0
    pulses = 0.0
    hold = 1.0
    p_load = 0.0
    m_a = 0.0
    m_b = 0.0
    # values computed at a hit and read by the updates of the same step
    eps = w = 0.0
    eqa = eqb = uqa_pi = uqb_pi = ev = uv = eda = edb = uda_pi = udb_pi = p_ramp = 0.0
    # SOGI constants (p = [k, omega, T])
    so_a = 0.5 * SOGI_W * ts
    so_ka = SOGI_K * so_a
    so_inv = 1.0 / (1.0 + so_ka + so_a * so_a)
    r_up = P_RATE * ts
    r_down = -P_RATE * ts
    # train inputs (constant in this scenario: speed 200 km/h, flat, power_scale 1, 27.5 kV)
    v_ref = max(SPEED_KMH, 0.0) / 3.6
    tr_s = min(max(1.0, 0.0), 1.0)
    tr_d = min(max(CAT_KV * 1.0, 0.0) / TP12, 1.0)
    grade = TP1 * GRADE
    row = 0
    lc = 0
    c = 0
    for k in range(n):
        t0 = k * dt
        t = t0
        ug = math.sqrt(2.0) * 1000.0 * CAT_KV * math.cos(2.0 * math.pi * CAT_F * t + CAT_PH) * 1.0
        hit = c == 0
        if hit:
            # sequencer outputs
            vcb = 0.0 if sq_s == OPEN else 1.0
            blocked = sq_s == OPEN or sq_s == WAIT_LOCK
            pulses = 0.0 if blocked else 1.0
            hold = 1.0 if blocked else 0.0
        e = 0.0
        if vcb > 0.5:
            e = ug / RATIO
        if hit:
            live = 0.0 if hold > 0.5 else 1.0
            # PLL outputs
            cth = math.cos(pl_th)
            sth = math.sin(pl_th)
            vd = pl_vp * cth + pl_qv * sth
            vq = -pl_vp * sth + pl_qv * cth
            amp = math.sqrt(pl_vp * pl_vp + pl_qv * pl_qv)
            eps = 0.0
            held = 1.0 - vcb > 0.5          # seq.open -> pll.hold: free-run with the breaker open
            if amp >= PLL_AMIN and amp > 0.0 and not held:
                eps = vq / amp
            w = PLL_W0 + PLL_KP * eps + pl_int
            if w > PLL_WMAX:
                w = PLL_WMAX
            elif w < PLL_WMIN:
                w = PLL_WMIN
            ed_lo = vd
            if vd > ED_HI:
                ed_lo = ED_HI
            elif vd < ED_LO:
                ed_lo = ED_LO
            # current loop a: Park of the SOGI outputs, q PI, decoupling
            da = sa_vp * cth + sa_qv * sth
            qa = -sa_vp * sth + sa_qv * cth
            eqa = -1.0 * qa
            uqa_pi = KP_I * eqa + live * iqa
            if uqa_pi > U_PI_MAX:
                uqa_pi = U_PI_MAX
            elif uqa_pi < -U_PI_MAX:
                uqa_pi = -U_PI_MAX
            uq_a = vq - WL * da - uqa_pi
            # current loop b
            db = sb_vp * cth + sb_qv * sth
            qb = -sb_vp * sth + sb_qv * cth
            eqb = -1.0 * qb
            uqb_pi = KP_I * eqb + live * iqb
            if uqb_pi > U_PI_MAX:
                uqb_pi = U_PI_MAX
            elif uqb_pi < -U_PI_MAX:
                uqb_pi = -U_PI_MAX
            uq_b = vq - WL * db - uqb_pi
            # voltage loop PI
            ev = sq_ref - udc
            uv = KP_V * ev + live * iv
            if uv > ID_MAX:
                uv = ID_MAX
            elif uv < -ID_MAX:
                uv = -ID_MAX
            udc_lo = udc
            if udc > ED_HI:
                udc_lo = ED_HI
            elif udc < ED_LO:
                udc_lo = ED_LO
            # train power (TrainModel.output at the hit), ramp, sequencer scale, auxiliaries
            vv = max(v, 0.0)
            resist = TP2 + (TP3 + TP4 * vv) * vv
            demand = TP0 * TP11 * (v_ref - vv) + resist + grade
            if demand >= 0.0:
                fe = min(demand, tr_s * TP5)
                plim = tr_s * tr_d * TP7
                if fe * vv > plim:
                    fe = plim / vv
            else:
                fe = max(demand, -tr_s * TP6)
                plim = tr_s * tr_d * TP8
                if -fe * vv > plim:
                    fe = -plim / vv
            pw = fe * vv
            if pw >= 0.0:
                p_dc = pw / (TP10 * TP9)
            else:
                p_dc = pw * TP9 / TP10
            p_sum = KW_GAIN * 0.0 + TRAIN_GAIN * p_dc
            dr = p_sum - zr
            if dr > r_up:
                dr = r_up
            elif dr < r_down:
                dr = r_down
            p_ramp = zr + dr
            p_load = p_ramp * sq_scale + P_AUX
            # voltage loop: feed-forward, sum, limit
            idr = uv + SHARE * p_load / ed_lo
            if idr > ID_MAX:
                idr = ID_MAX
            elif idr < -ID_MAX:
                idr = -ID_MAX
            # current loop a: d PI, inverse Park, modulation
            eda = idr - da
            uda_pi = KP_I * eda + live * ida
            if uda_pi > U_PI_MAX:
                uda_pi = U_PI_MAX
            elif uda_pi < -U_PI_MAX:
                uda_pi = -U_PI_MAX
            ud_a = vd + WL * qa - uda_pi
            m_a = (ud_a * cth - uq_a * sth) / udc_lo
            if m_a > 1.0:
                m_a = 1.0
            elif m_a < -1.0:
                m_a = -1.0
            # current loop b
            edb = idr - db
            udb_pi = KP_I * edb + live * idb
            if udb_pi > U_PI_MAX:
                udb_pi = U_PI_MAX
            elif udb_pi < -U_PI_MAX:
                udb_pi = -U_PI_MAX
            ud_b = vd + WL * qb - udb_pi
            m_b = (ud_b * cth - uq_b * sth) / udc_lo
            if m_b > 1.0:
                m_b = 1.0
            elif m_b < -1.0:
                m_b = -1.0
        # SPWM (every base step): gates, held over the step
        ph = FC * t + SHIFT_A
        ph -= math.floor(ph)
        car = 1.0 - 4.0 * abs(ph - 0.5)
        ga = 1.0 if m_a > car else 0.0
        gb = 1.0 if -m_a > car else 0.0
        ph = FC * t + SHIFT_B
        ph -= math.floor(ph)
        car = 1.0 - 4.0 * abs(ph - 0.5)
        gc = 1.0 if m_b > car else 0.0
        gd = 1.0 if -m_b > car else 0.0
        s_a = 0.0
        if ga > 0.5:
            s_a += 1.0
        if gb > 0.5:
            s_a -= 1.0
        s_b = 0.0
        if gc > 0.5:
            s_b += 1.0
        if gd > 0.5:
            s_b -= 1.0
        if lc == 0:
            log[row, 0] = t
            log[row, 1] = udc
            log[row, 2] = i1
            log[row, 3] = i2
            row += 1
        lc += 1
        if lc == dec:
            lc = 0
        if hit:
            # sequencer update (start-up: wait for lock, reference ramp, load ramp; no section)
            if sq_s == RAMP_LOAD:
                sq_scale = sq_scale + ts / SEQ_LOAD_RAMP
                if sq_scale >= 1.0:
                    sq_scale = 1.0
                    sq_s = RUN
            elif sq_s == WAIT_LOCK:
                if abs(eps) < SEQ_LOCK_EPS:
                    sq_timer += ts
                else:
                    sq_timer = 0.0
                if sq_timer >= SEQ_LOCK_T:
                    sq_s = RAMP_REF
                    sq_ref = min(udc, SEQ_REF)
            elif sq_s == RAMP_REF:
                sq_ref += SEQ_RAMP * ts
                if sq_ref >= SEQ_REF:
                    sq_ref = SEQ_REF
                    sq_s = RAMP_LOAD
            # PLL update: SOGI step at w, angle, integrator with clamping
            a = 0.5 * w * ts
            ka = PLL_K * a
            inv = 1.0 / (1.0 + ka + a * a)
            ubar = 1.5 * e - 0.5 * pl_prev
            g1 = 2.0 * a * (PLL_K * (ubar - pl_vp) - pl_qv)
            g2 = 2.0 * a * pl_vp
            pl_vp, pl_qv = pl_vp + (g1 - a * g2) * inv, pl_qv + (a * g1 + (1.0 + ka) * g2) * inv
            pl_prev = e
            th = pl_th + ts * w
            th -= TWO_PI * math.floor(th / TWO_PI)
            if th >= TWO_PI:
                th = 0.0
            pl_th = th
            g = PLL_KI * eps
            wu = PLL_W0 + PLL_KP * eps + pl_int
            if (wu - w) * g > 0.0:
                g = 0.0
            pl_int += ts * g
            # current SOGIs (inputs: the winding currents)
            ubar = 1.5 * i1 - 0.5 * sa_prev
            g1 = 2.0 * so_a * (SOGI_K * (ubar - sa_vp) - sa_qv)
            g2 = 2.0 * so_a * sa_vp
            sa_vp, sa_qv = sa_vp + (g1 - so_a * g2) * so_inv, sa_qv + (so_a * g1 + (1.0 + so_ka) * g2) * so_inv
            sa_prev = i1
            ubar = 1.5 * i2 - 0.5 * sb_prev
            g1 = 2.0 * so_a * (SOGI_K * (ubar - sb_vp) - sb_qv)
            g2 = 2.0 * so_a * sb_vp
            sb_vp, sb_qv = sb_vp + (g1 - so_a * g2) * so_inv, sb_qv + (so_a * g1 + (1.0 + so_ka) * g2) * so_inv
            sb_prev = i2
            # PI integrators, clamping anti-windup, level reset
            if hold > 0.5:
                iqa = 0.0
                iqb = 0.0
                iv = 0.0
                ida = 0.0
                idb = 0.0
            g = KI_I * eqa
            if (KP_I * eqa + iqa + 0.0 - uqa_pi) * g > 0.0:
                g = 0.0
            iqa += ts * g
            g = KI_I * eqb
            if (KP_I * eqb + iqb + 0.0 - uqb_pi) * g > 0.0:
                g = 0.0
            iqb += ts * g
            g = KI_V * ev
            if (KP_V * ev + iv + 0.0 - uv) * g > 0.0:
                g = 0.0
            iv += ts * g
            zr = p_ramp
            g = KI_I * eda
            if (KP_I * eda + ida + 0.0 - uda_pi) * g > 0.0:
                g = 0.0
            ida += ts * g
            g = KI_I * edb
            if (KP_I * edb + idb + 0.0 - udb_pi) * g > 0.0:
                g = 0.0
            idb += ts * g
        # HBridge.update (every base step): the diodes' conduction sign from i, e, udc at t
        za = _conduction(i1, e, udc)
        zb = _conduction(i2, e, udc)
        # ode4 over [t, t + dt]
        x1 = i1
        x2 = i2
        x3 = udc
        x4 = i_f
        x5 = uc2
        x6 = v
        d1 = d2 = d3 = d4 = d5 = d6 = 0.0
        k1 = k2 = k3 = k4 = k5 = k6 = 0.0
        dia = 0.0
        dib = 0.0
        for s in range(4):
            if s > 0:
                aa = h if s < 3 else dt
                i1 = x1 + aa * d1
                i2 = x2 + aa * d2
                udc = x3 + aa * d3
                i_f = x4 + aa * d4
                uc2 = x5 + aa * d5
                v = x6 + aa * d6
                if s != 2:                   # stages 1 and 2 are both at t + dt/2
                    ug = math.sqrt(2.0) * 1000.0 * CAT_KV * math.cos(2.0 * math.pi * CAT_F * (t0 + aa) + CAT_PH) * 1.0
                e = 0.0
                if vcb > 0.5:
                    e = ug / RATIO
            # H-bridges (pulses released: S udc, S i; blocked: diodes with the conduction sign
            # decided at t: blocksim re-evaluates the continuous outputs at stage 0 after the updates)
            if pulses > 0.5:
                ua = s_a * udc
                ja = s_a * i1
                dia = 0.0
                ub = s_b * udc
                jb = s_b * i2
                dib = 0.0
            else:
                if za * i1 > 0.0:
                    ua = za * udc
                    ja = za * i1
                else:
                    ua = min(max(e, -udc), udc)
                    ja = 0.0
                dia = 1.0
                if zb * i2 > 0.0:
                    ub = zb * udc
                    jb = zb * i2
                else:
                    ub = min(max(e, -udc), udc)
                    jb = 0.0
                dib = 1.0
            i_load = p_load / max(udc, UDC_MIN)
            # derivatives: transformer windings, DC link, train
            if vcb > 0.5:
                e_d = ug / RATIO
                d1 = (e_d - RN * i1 - ua) / LN
                d2 = (e_d - RN * i2 - ub) / LN
            else:
                d1 = 0.0
                d2 = 0.0
            sdc = -i_load + ja + jb
            if udc > CH_ON:
                sdc -= udc / CH_R
            d3 = (sdc - i_f) / CD
            d4 = (udc - uc2 - R2 * i_f) / L2
            d5 = i_f / C2
            vv = max(v, 0.0)
            resist = TP2 + (TP3 + TP4 * vv) * vv
            demand = TP0 * TP11 * (v_ref - vv) + resist + grade
            if demand >= 0.0:
                fe = min(demand, tr_s * TP5)
                plim = tr_s * tr_d * TP7
                if fe * vv > plim:
                    fe = plim / vv
            else:
                fe = max(demand, -tr_s * TP6)
                plim = tr_s * tr_d * TP8
                if -fe * vv > plim:
                    fe = -plim / vv
            ffr = max(min(demand - fe, 0.0), -TP13)
            net = fe + ffr - resist - grade
            if v <= 0.0 and net < 0.0:
                d6 = 0.0
            else:
                d6 = net / TP0
            ws = 1.0 if s == 0 or s == 3 else 2.0
            k1 += ws * d1
            k2 += ws * d2
            k3 += ws * d3
            k4 += ws * d4
            k5 += ws * d5
            k6 += ws * d6
        i1 = x1 + dt / 6.0 * k1
        i2 = x2 + dt / 6.0 * k2
        udc = x3 + dt / 6.0 * k3
        i_f = x4 + dt / 6.0 * k4
        uc2 = x5 + dt / 6.0 * k5
        v = x6 + dt / 6.0 * k6
        # Transformer.project: open breaker, or a blocked bridge's current through zero
        if vcb <= 0.5:
            i1 = 0.0
            i2 = 0.0
        else:
            if dia > 0.5 and x1 * i1 < 0.0:
                i1 = 0.0
            if dib > 0.5 and x2 * i2 < 0.0:
                i2 = 0.0
        c += 1
        if c == nctrl:
            c = 0
    if lc == 0:
        log[row, 0] = n * dt
        log[row, 1] = udc
        log[row, 2] = i1
        log[row, 3] = i2
        row += 1
    return row


def log_rows(n: int, dec: int) -> int:
    return n // dec + 1


def run_fused(n: int, dt: float, buf: np.ndarray | None = None, udc0: float = UDC0) -> np.ndarray:
    nctrl = int(round(TS_CTRL / dt))
    if buf is None:
        buf = np.zeros((log_rows(n, DEC), 4))
    rows = fused(n, dt, nctrl, DEC, buf, udc0)
    return buf[:rows]


# -- diagram variants ------------------------------------------------------------------------

_LETTERS = "abcdefgh"
_INDEXED_PORTS = {"e_split": "y", "i_split": "y", "u_ab": "u", "diode": "u", "i_dc": "u"}


def _index(ep: str) -> int | None:
    blk, port = ep.split(".", 1)
    if len(blk) == 2 and blk[0] in "cb" and blk[1] in _LETTERS:
        return _LETTERS.index(blk[1]) + 1
    pre = _INDEXED_PORTS.get(blk)
    if pre and port.startswith(pre) and port[len(pre):].isdigit():
        return int(port[len(pre):])
    return None


def _with_index(ep: str, k: int) -> str:
    blk, port = ep.split(".", 1)
    if len(blk) == 2 and blk[0] in "cb" and blk[1] in _LETTERS:
        return f"{blk[0]}{_LETTERS[k - 1]}.{port}"
    return f"{blk}.{_INDEXED_PORTS[blk]}{k}"


def _split_conn(c: str) -> tuple[str, list[str]]:
    src, dst = (s.strip() for s in c.split("->"))
    dsts = [d.strip() for d in dst.strip("[]").split(",")] if dst.startswith("[") else [dst]
    return src, dsts


def _join_conn(src: str, dsts: list[str]) -> str:
    return f"{src} -> {dsts[0]}" if len(dsts) == 1 else f"{src} -> [{', '.join(dsts)}]"


def _pairs(conns: list[str]) -> set[tuple[str, str]]:
    return {(s, d) for c in conns for s, ds in [_split_conn(c)] for d in ds}


def variant_text(n_bridges: int = 2, dt: float = DT) -> str:
    """The diagram's YAML with ``n_bridges`` converters on the DC link and base step ``dt``
    (solver dt and the PWM's dt_s): bridge k is current loop c<letter> and switching bridge
    b<letter> (ca/ba, cb/bb, cc/bc, ...), carrier k shifted by (k - 1) * 180 / n degrees."""
    with open(DIAGRAM) as f:
        d = yaml.safe_load(f)
    n = n_bridges
    d["solver"]["dt"] = float(dt)
    d["parameters"]["dt_s"] = float(dt)
    blocks = {}
    for name, spec in d["blocks"].items():
        if name in ("cb", "bb"):
            continue
        if name == "ca":
            for k in range(1, n + 1):
                blocks[f"c{_LETTERS[k - 1]}"] = dict(spec, params=dict(spec["params"]))
        elif name == "ba":
            for k in range(1, n + 1):
                shift = 180.0 * (k - 1) / n
                blocks[f"b{_LETTERS[k - 1]}"] = dict(spec, params=dict(spec["params"], shift_deg=shift))
        else:
            blocks[name] = spec
    for name in ("e_split", "i_split"):
        blocks[name]["params"]["n_outputs"] = n
    for name in ("u_ab", "diode", "i_dc"):
        blocks[name]["params"]["n_inputs"] = n
    blocks["vloop"]["params"]["n_bridges"] = n
    d["blocks"] = blocks
    conns = []
    for c in d["connections"]:
        src, dsts = _split_conn(c)
        si = _index(src)
        if si == 2:
            continue                    # regenerated from bridge 1's connection
        if si == 1:
            for k in range(1, n + 1):
                ds = [_with_index(x, k) if _index(x) == 1 else x for x in dsts
                      if _index(x) == 1 or (_index(x) is None and k == 1)]
                conns.append(_join_conn(_with_index(src, k), ds))
        else:
            ds = []
            for x in dsts:
                xi = _index(x)
                if xi is None:
                    ds.append(x)
                elif xi == 1:
                    ds.extend(_with_index(x, k) for k in range(1, n + 1))
            conns.append(_join_conn(src, ds))
    d["connections"] = conns
    if n < 2:
        d["log"]["signals"] = [s for s in d["log"]["signals"] if not s.startswith("cb.")]
        d.pop("metrics", None)
    return yaml.safe_dump(d, sort_keys=False)


def compile_variant(n_bridges: int, dt: float):
    """A compiled variant and its load + compile time. A 2-bridge variant comes from the file with
    the override ``dt_s`` where the diagram's solver dt follows that parameter; otherwise (and for
    other bridge counts) from the edited YAML text."""
    t0 = time.perf_counter()
    if n_bridges == 2:
        model = blocksim.load(DIAGRAM, overrides={"dt_s": dt})
        if model.solver["dt"] == dt:
            return model.compile(), time.perf_counter() - t0
    model = blocksim.load_string(variant_text(n_bridges, dt), name=f"dual_rectifier_{n_bridges}b_{dt * 1e6:g}us",
                                 base_dir=DIAG_DIR)
    sim = model.compile()
    return sim, time.perf_counter() - t0


# -- checks and contenders -------------------------------------------------------------------

def compare(sim, seconds: float, udc0: float = UDC0) -> tuple[float, float, str]:
    """max |diff| of dc.udc and xf.i between the fused loop and blocksim over ``seconds``; the
    relative difference (to the largest value of each signal) and the sequencer's last state."""
    n = int(round(seconds / sim.dt))
    ref = sim.run(stop_time=n * sim.dt, log=None)
    got = run_fused(n, sim.dt, udc0=udc0)
    want = np.column_stack([ref.time, ref["dc.udc"], ref["xf.i"]])
    if got.shape != want.shape:
        return math.inf, math.inf, f"shapes differ: {got.shape} vs {want.shape}"
    dif = np.abs(got - want)
    absd = float(dif[:, 1:].max())
    rel = float(max(dif[:, j].max() / max(np.abs(want[:, j]).max(), 1e-300) for j in (1, 2, 3)))
    state = ref["seq.state"][-1]
    info = (f"udc {dif[:, 1].max():.3g} V, i1 {dif[:, 2].max():.3g} A, i2 {dif[:, 3].max():.3g} A, time "
            f"{dif[:, 0].max():.3g} s; at {n * sim.dt:g} s udc = {want[-1, 1]:.2f} V, |i| max "
            f"{np.abs(want[:, 2:]).max():.1f} A, sequencer state {state:g}")
    return absd, rel, info


def raw_contender(sim, n: int, name: str = "blocksim raw chunk (log to buffer, dec 5)") -> Contender:
    m = sim.module
    buf = np.zeros((n // DEC + 2, m.N_LOG))

    def raw():
        sim.reset()
        return m.chunk(0, n, sim.dt, sim.mem, buf, True, DEC)

    return Contender(name, raw, n)


def rtf(c: Contender, dt: float, which: str = "best") -> float:
    return c.rate(which) * dt


def ns(c: Contender, which: str = "best") -> float:
    return 1e9 / c.rate(which)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=7, help="timed rounds of the main comparison (default 7)")
    ap.add_argument("--scale-reps", type=int, default=5, help="timed rounds of the scaling runs (default 5)")
    ap.add_argument("--stop", type=float, default=10.0, help="simulated seconds per run (default 10)")
    ap.add_argument("--check-s", type=float, default=1.0, help="simulated seconds of the equality check (default 1)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the dt and bridge-count scaling")
    args = ap.parse_args()
    TOL = 1e-9

    print(machine_line())
    t0 = time.perf_counter()
    model = blocksim.load(DIAGRAM)
    sim = model.compile()
    t_compile = time.perf_counter() - t0
    m = sim.module
    print(f"diagram: {os.path.relpath(DIAGRAM, REPO)}, scenario {model.scenario['name'] if model.scenario else '-'}, "
          f"dt = {sim.dt:g} s, ode4, controllers at {TS_CTRL:g} s, log decimation {DEC}")
    print(f"blocksim schedule: {sim.digest}, {len(sim.layout.nodes)} blocks, {m.N_X} continuous and {m.N_Z} discrete "
          f"states, {m.N_MEM} doubles of mem, {sim.source.count('def segment')} segment functions; "
          f"load + compile {t_compile:.1f} s")
    text_sim, t_text = compile_variant(2, DT)
    same = text_sim.digest == sim.digest
    print(f"check: the generated 2-bridge, 10 us variant text compiles to the same schedule: "
          f"{'yes' if same else 'NO (' + text_sim.digest + ')'} ({t_text:.1f} s)")
    conns_file = yaml.safe_load(open(DIAGRAM))["connections"]
    conns_var = yaml.safe_load(variant_text(2, DT))["connections"]
    if _pairs(conns_file) != _pairs(conns_var):
        print("check: the 2-bridge variant's connections differ from the file's: the variants are not trustworthy")
    t0 = time.perf_counter()
    run_fused(10, DT)
    print(f"fused loop compiled in {time.perf_counter() - t0:.1f} s")

    # -- equality check first --------------------------------------------------------------
    absd, rel, info = compare(sim, args.check_s)
    ok = rel <= TOL
    print(f"check: fused loop vs blocksim run, {args.check_s:g} s ({int(round(args.check_s / DT))} steps, "
          f"{int(round(args.check_s / DT)) // DEC + 1} logged rows): max |diff| {info}; relative {rel:.3g} "
          f"(tolerance {TOL:g}): {'OK' if ok else 'MISMATCH'}")
    if not ok:
        print("the fused loop does not reproduce blocksim's outputs: its timings are not comparable")
    # the diode path (pulses blocked, conduction state, clamp) does not run in stable_flat, where the
    # link starts at 3600 V above the winding's peak emf: check it with a precharge from 0 V
    sim0 = blocksim.load(DIAGRAM, overrides={"udc0_v": 0.0}).compile()
    absd0, rel0, info0 = compare(sim0, 0.3, udc0=0.0)
    print(f"check: the same with udc0_v = 0 (diode precharge, then start-up), 0.3 s: max |diff| {info0}; "
          f"relative {rel0:.3g}: {'OK' if rel0 <= TOL else 'MISMATCH'}")

    # -- timing ----------------------------------------------------------------------------
    n = int(round(args.stop / DT))
    stop = n * DT
    flog = np.zeros((log_rows(n, DEC), 4))
    nctrl = int(round(TS_CTRL / DT))
    cs = [
        Contender("blocksim run, log in memory", lambda: sim.run(stop_time=stop, log=None), n),
        raw_contender(sim, n),
        Contender("blocksim run, no log", lambda: sim.run(stop_time=stop, log=False), n),
        Contender("hand-fused numba loop (log to buffer)", lambda: fused(n, DT, nctrl, DEC, flog), n),
    ]
    interleave(cs, args.reps)
    fz = cs[3]
    print()
    print(rate_table(cs, f"dual rectifier, {n} steps ({stop:g} s simulated at dt = {DT * 1e6:g} us), "
                         f"{args.reps} interleaved rounds:"))
    print("real-time factor (simulated s per wall s, best / median):")
    for c in cs:
        print(f"  {c.name}: {rtf(c, DT):.1f} / {rtf(c, DT, 'median'):.1f}")
    print("ratios (speed of blocksim over the hand-fused loop):")
    for c in cs[:3]:
        print(ratio_line(c, fz, goal=GOAL, label=f"{c.name} / fused"))
    # the last timed rounds left both logs of the full run: compare them over the whole run
    res = sim.run(stop_time=stop, log=None)
    fz.fn()
    full = np.column_stack([res.time, res["dc.udc"], res["xf.i"]])
    dfull = np.abs(flog - full)[:, 1:].max(axis=0) if flog.shape == full.shape else [math.inf] * 3
    print(f"check over the whole {stop:g} s run: max |diff| udc {dfull[0]:.3g} V, i1 {dfull[1]:.3g} A, "
          f"i2 {dfull[2]:.3g} A (udc at the end {full[-1, 1]:.2f} V)")
    print(f"notes: blocksim logs the diagram's {m.N_LOG} columns, the fused loop 4 (t, dc.udc, xf.i), both every "
          f"{DEC}th step; 'run' includes its chunking (1 s, 100000 steps, per call of chunk), snapshot and NaN check.")
    if args.no_scaling:
        return 0

    # -- scaling with dt -------------------------------------------------------------------
    print()
    print("compiling the variants (dt 5 and 20 us; 1, 3 and 4 bridges) ...")
    sims_dt = {DT: sim}
    comp_times = {}
    for dt in (5e-6, 2e-5):
        sims_dt[dt], comp_times[("dt", dt)] = compile_variant(2, dt)
    sims_nb = {2: sim}
    for nb in (1, 3, 4):
        sims_nb[nb], comp_times[("nb", nb)] = compile_variant(nb, DT)
    print("  load + compile: " + ", ".join(
        f"{'dt ' + format(key[1] * 1e6, 'g') + ' us' if key[0] == 'dt' else str(key[1]) + ' bridges'} "
        f"{tc:.1f} s" for key, tc in comp_times.items()))
    for dt in (5e-6, 2e-5):
        absd, rel, info = compare(sims_dt[dt], 0.3)
        print(f"check at dt = {dt * 1e6:g} us, 0.3 s: fused vs blocksim max |diff| {info.split(';')[0]}; relative "
              f"{rel:.3g}: {'OK' if rel <= TOL else 'MISMATCH'}")

    dts = sorted(sims_dt)
    rows_dt = {}
    scs = []
    for dt in dts:
        s_ = sims_dt[dt]
        nn = int(round(args.stop / dt))
        st = nn * dt
        buf = np.zeros((log_rows(nn, DEC), 4))
        nc = int(round(TS_CTRL / dt))
        trio = [Contender(f"dt {dt * 1e6:g} us: blocksim run, log in memory",
                          (lambda s_=s_, st=st: s_.run(stop_time=st, log=None)), nn),
                Contender(f"dt {dt * 1e6:g} us: blocksim run, no log",
                          (lambda s_=s_, st=st: s_.run(stop_time=st, log=False)), nn),
                Contender(f"dt {dt * 1e6:g} us: hand-fused loop",
                          (lambda nn=nn, dt=dt, nc=nc, buf=buf: fused(nn, dt, nc, DEC, buf)), nn)]
        rows_dt[dt] = trio
        scs += trio
    # -- scaling with the number of bridges ------------------------------------------------
    rows_nb = {}
    for nb in sorted(sims_nb):
        s_ = sims_nb[nb]
        pair = [Contender(f"{nb} bridges: blocksim run, log in memory",
                          (lambda s_=s_: s_.run(stop_time=stop, log=None)), n),
                Contender(f"{nb} bridges: blocksim run, no log",
                          (lambda s_=s_: s_.run(stop_time=stop, log=False)), n)]
        rows_nb[nb] = pair
        scs += pair
    interleave(scs, args.scale_reps)

    print()
    print(f"scaling with dt: {args.stop:g} s simulated, 2 bridges, controllers at 100 us, "
          f"{args.scale_reps} interleaved rounds (best times):")
    print(f"  {'dt':>6}  {'steps':>8}  {'ctrl every':>10}  {'blocksim log ns/step':>20}  {'no log ns/step':>14}  "
          f"{'fused ns/step':>13}  {'RTF log':>8}  {'RTF no log':>10}  {'RTF fused':>9}  "
          f"{'log/fused':>9}  {'no log/fused':>12}")
    for dt in dts:
        a, b, f_ = rows_dt[dt]
        print(f"  {dt * 1e6:4g}us  {a.steps:>8d}  {int(round(TS_CTRL / dt)):>7d} st  {ns(a):>20.1f}  {ns(b):>14.1f}  "
              f"{ns(f_):>13.1f}  {rtf(a, dt):>8.1f}  {rtf(b, dt):>10.1f}  {rtf(f_, dt):>9.1f}  "
              f"{f_.best / a.best:>9.3f}  {f_.best / b.best:>12.3f}")
    a5, a20 = rows_dt[dts[0]][0], rows_dt[dts[-1]][0]
    print(f"  wall time of {args.stop:g} s simulated: x{a5.best / a20.best:.2f} from dt 20 us to 5 us "
          f"(steps x{a5.steps / a20.steps:.0f}); cost per step x{ns(a5) / ns(a20):.2f}")

    print()
    print(f"scaling with the number of bridges: {stop:g} s simulated at dt = 10 us, {args.scale_reps} "
          f"interleaved rounds (best times; fused loop for 2 bridges only: {ns(fz):.1f} ns/step):")
    print(f"  {'bridges':>7}  {'blocks':>6}  {'mem':>5}  {'log ns/step':>11}  {'ns/step/bridge':>14}  "
          f"{'no log ns/step':>14}  {'ns/step/bridge':>14}  {'RTF log':>8}  {'RTF no log':>10}")
    nbs = sorted(rows_nb)
    for nb in nbs:
        a, b = rows_nb[nb]
        s_ = sims_nb[nb]
        print(f"  {nb:>7d}  {len(s_.layout.nodes):>6d}  {s_.module.N_MEM:>5d}  {ns(a):>11.1f}  {ns(a) / nb:>14.1f}  "
              f"{ns(b):>14.1f}  {ns(b) / nb:>14.1f}  {rtf(a, DT):>8.1f}  {rtf(b, DT):>10.1f}")
    for j, label in ((0, "log in memory"), (1, "no log")):
        y = np.array([ns(rows_nb[nb][j]) for nb in nbs])
        slope, icpt = np.polyfit(np.array(nbs, dtype=float), y, 1)
        print(f"  least squares, {label}: {icpt:.1f} ns/step + {slope:.1f} ns/step per bridge")
    return 0


if __name__ == "__main__":
    sys.exit(main())
