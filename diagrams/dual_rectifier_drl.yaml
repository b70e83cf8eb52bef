# CRH5 traction power unit (the plant of dual_rectifier_pi.yaml, unchanged) under one TD3 agent
# that replaces the voltage loop and all four current PIs (the study's DRL control): every 1 ms
# it observes the DC-link voltage error, both converters' q-axis current errors, their
# integrals, both d-axis currents and P/e_d, the power demand over the grid voltage's d component (9 numbers), and acts with one shared d-axis compensation
# U_dRL (u_d* = e_d - U_dRL for both converters) and one q-axis voltage per converter
# (u_q* = U_qRL, U_qRL1). The policy file is shipped in policies/; `blocksim train` makes a new
# one from the 'training' section below. Scenarios: the same files as the PI diagram.
blocksim: 1
name: dual_rectifier_drl
description: CRH5 dual rectifier under one TD3 agent (replaces every PI)
scenario: scenarios/stable_flat.yaml
solver: {method: ode4, dt: dt_s, stop_time: 3.0}
parameters:
  dt_s: 1.0e-5              # base step (the PWM is sampled at it)
  ts_ctrl_s: 1.0e-4         # controller sample period (10 kHz)
  # catenary
  grid_times_s: [0.0]
  grid_kv: [27.5]
  dead_start_s: []          # neutral sections: dead catenary on [start, end)
  dead_end_s: []
  udc_ramp_v_s: 3000        # U_dc* ramp after a restart (from the sagged voltage back to 3600 V)
  # track and train (profiles are slow: sampled at the controller rate)
  speed_times_s: [0.0]
  speed_kmh: [200.0]
  grade_times_s: [0.0]
  grade_permille: [0.0]
  v0_kmh: 200.0
  p_rate_w_s: 2.0e6         # rate limit of the DC-link power demand (traction control ramps)
  p_aux_w: 50.0e3           # auxiliary load of the power unit, always on (it drains the link in a neutral section)
  use_power_table: 0        # 1: the load follows power_table_kw instead of the train model
  table_times_s: [0.0, 1.0]
  table_kw: [0.0, 0.0]
  # plant
  ratio: 25000 / 1770
  ln_h: 5.4e-3
  rn_ohm: 0.15
  cd_f: 6.0e-3
  filter_on: true
  udc0_v: 3600
  chopper_on_v: 4000        # braking chopper (CHF) threshold
  udc_min_load_v: 2800      # below this the traction inverter derates: its power falls with the voltage
  # control: one agent for the voltage loop and all four current loops
  udc_ref_v: 3600
  ts_agent_s: 1.0e-3        # the agent acts every 1 ms
  shaped_reward: 1          # 1: the study's shaped reward; 0: the unified one
  iq_balance_a_a: 0.1       # q-current references -/+k (i_d - i_d1) that balance the two converters' power
                            # through the wL coupling (docs/training.md, "The power split"); 0: i_q* = 0, the study's
  avg_1ms_num: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]   # a 1 ms moving average at ts_ctrl_s (10 taps)
  avg_1ms_den: [1, 0, 0, 0, 0, 0, 0, 0, 0, 0]
  notch_r: 0.9              # pole radius of the 100 Hz notch in the agent's voltage-error observation
                            # (docs/training.md, "The 100 Hz notch"); 1: no notch
  notch_w_rad: 2 * pi * 100 * ts_ctrl_s
  notch_gain: (1 - 2 * notch_r * cos(notch_w_rad) + notch_r * notch_r) / (2 - 2 * cos(notch_w_rad))  # unit DC gain
  iq_notch_r: 0.8           # pole radius of the notch in the agent's q-current-error observations (docs/training.md,
  iq_notch_hz: 300          # "The q-current notch"); 1: no notch
  iq_notch_w_rad: 2 * pi * iq_notch_hz * ts_ctrl_s
  iq_notch_gain: (1 - 2 * iq_notch_r * cos(iq_notch_w_rad) + iq_notch_r * iq_notch_r) / (2 - 2 * cos(iq_notch_w_rad))
blocks:
  cat:    {type: supply.Catenary, params: {times_s: grid_times_s, kv_rms: grid_kv,
                                           dead_start_s: dead_start_s, dead_end_s: dead_end_s}}
  seq:    {type: supply.NeutralSectionSequencer, params: {dead_start_s: dead_start_s, dead_end_s: dead_end_s,
                                                          udc_ref_v: udc_ref_v, udc_ramp_v_s: udc_ramp_v_s},
           sample_time: ts_ctrl_s}
  xf:     {type: power.Transformer, params: {ratio: ratio, ln_h: ln_h, rn_ohm: rn_ohm}}
  e_split: {type: routing.Demux, params: {n_outputs: 2}}
  i_split: {type: routing.Demux, params: {n_outputs: 2}}
  pll:    {type: grid.SOGIPLL, params: {external_hold: level}, sample_time: ts_ctrl_s}
  ba:     {type: subsystem, file: lib/bridge_switching.yaml, params: {shift_deg: 0, dt_s: dt_s}}
  bb:     {type: subsystem, file: lib/bridge_switching.yaml, params: {shift_deg: 90, dt_s: dt_s}}
  u_ab:   {type: routing.Mux, params: {n_inputs: 2}}
  diode:  {type: routing.Mux, params: {n_inputs: 2}}
  i_dc:   {type: routing.Mux, params: {n_inputs: 2}}
  dc:     {type: power.DCLink, params: {cd_f: cd_f, filter: filter_on, udc0_v: udc0_v, chopper_on_v: chopper_on_v}}
  speed:  {type: sources.PiecewiseLinear, params: {times: speed_times_s, values: speed_kmh}, sample_time: ts_ctrl_s}
  grade:  {type: sources.PiecewiseLinear, params: {times: grade_times_s, values: grade_permille}, sample_time: ts_ctrl_s}
  train:  {type: traction.TrainModel, params: {v0_kmh: v0_kmh}}
  table:  {type: sources.PiecewiseLinear, params: {times: table_times_s, values: table_kw}, sample_time: ts_ctrl_s}
  kw:     {type: math.Gain, params: {k: 1000 * use_power_table}, sample_time: ts_ctrl_s}
  train_w: {type: math.Gain, params: {k: 1 - use_power_table}, sample_time: ts_ctrl_s}
  one:    {type: sources.Constant, params: {value: 1}}
  aux:    {type: sources.Constant, params: {value: p_aux_w}}
  p_sum:  {type: math.Sum, params: {signs: "++"}, sample_time: ts_ctrl_s}
  p_ramp: {type: math.RateLimiter, params: {rising_per_s: p_rate_w_s, falling_per_s: -p_rate_w_s},
           sample_time: ts_ctrl_s}
  p_seq:  {type: math.Product, params: {ops: "**"}, sample_time: ts_ctrl_s}
  p_load: {type: math.Sum, params: {signs: "++"}, sample_time: ts_ctrl_s}
  load:   {type: traction.ConstantPowerLoad, params: {udc_min_v: udc_min_load_v}}
  ca:     {type: subsystem, file: lib/drl_bridge.yaml, params: {ts_s: ts_ctrl_s}}
  cb:     {type: subsystem, file: lib/drl_bridge.yaml, params: {ts_s: ts_ctrl_s}}
  # the agent: observation [e_udc, e_iq, e_iq1, their integrals, i_d, i_d1, P/e_d], actions [U_dRL, U_qRL, U_qRL1]
  # the voltage error averaged over the agent's period before the agent samples it: sampled
  # at 1 kHz without it, the switching ripple aliases into a mean offset of 1 to 3 V that the
  # integral term then holds in place (docs/training.md, "Anti-aliasing"). The error is zeroed
  # while the pulses are held, so that the average starts from zero at a restart as the agent's
  # integrals do.
  e_udc:  {type: math.Sum, params: {signs: "+-"}, sample_time: ts_ctrl_s}
  running: {type: math.Sum, params: {signs: "+-"}, sample_time: ts_ctrl_s}
  e_run:  {type: math.Product, params: {ops: "**"}, sample_time: ts_ctrl_s}
  e_avg:  {type: discrete.TransferFunction, sample_time: ts_ctrl_s, params: {num: avg_1ms_num, den: avg_1ms_den}}
  # the agent observes the average through a 100 Hz notch (the reward sees it without): the 100 Hz
  # ripple is the single-phase power pulsation, which the d-axis action cannot remove at 1 kHz;
  # fed back, it only adds a 150 Hz grid-current harmonic and raises the ripple
  notch:  {type: discrete.TransferFunction, sample_time: ts_ctrl_s,
           params: {num: [notch_gain, -2 * notch_gain * cos(notch_w_rad), notch_gain],
                    den: [1, -2 * notch_r * cos(notch_w_rad), notch_r * notch_r]}}
  iq:     {type: routing.Mux, params: {n_inputs: 2}}
  # the q-axis errors e_iq = i_q* - i_q, i_q* = [-k, k] x (i_d - i_d1) averaged over 1 ms (zero when k = 0);
  # the agent observes them through a notch at iq_notch_hz (the reward sees them without): sampled at
  # 1 kHz, i_q carries the carrier's sidebands (400 and 600 Hz in the dq frame) folded onto 400 Hz
  # (docs/training.md, "The q-current notch")
  e_iq:   {type: math.Sum, params: {signs: "--"}, sample_time: ts_ctrl_s}
  iq_notch: {type: discrete.TransferFunction, sample_time: ts_ctrl_s,
             params: {num: [iq_notch_gain, -2 * iq_notch_gain * cos(iq_notch_w_rad), iq_notch_gain],
                      den: [1, -2 * iq_notch_r * cos(iq_notch_w_rad), iq_notch_r * iq_notch_r]}}
  id_diff: {type: math.Sum, params: {signs: "+-"}, sample_time: ts_ctrl_s}
  id_diff_avg: {type: discrete.TransferFunction, sample_time: ts_ctrl_s, params: {num: avg_1ms_num, den: avg_1ms_den}}
  id_diff2: {type: routing.Mux, params: {n_inputs: 2}}
  iq_ref: {type: math.Gain, params: {k: [iq_balance_a_a, -iq_balance_a_a]}, sample_time: ts_ctrl_s}
  extra:  {type: routing.Mux, params: {n_inputs: 3}}
  err:    {type: routing.Mux, params: {n_inputs: 2}}
  # P/e_d, the load current the PI's feed-forward divides out (e_d floored at 1 kV: it is 0 in a neutral section)
  vd_lo:  {type: math.Saturation, params: {lower: 1000, upper: 1.0e9}, sample_time: ts_agent_s}
  i_ff:   {type: math.Product, params: {ops: "*/"}, sample_time: ts_agent_s}
  reward: {type: controllers.Reward, params: {shaped: shaped_reward}, sample_time: ts_agent_s}
  agent:  {type: controllers.DRLAgent, params: {policy: policies/dual_rectifier_drl.npz, n_extra: 3, hold: level,
                                                integral_limit: 50, record_steps: 1000},
           sample_time: ts_agent_s}
  act:    {type: routing.Demux, params: {n_outputs: 3}}
connections:
  - cat.u -> xf.u_grid
  - seq.vcb -> xf.vcb
  - u_ab.y -> xf.u_ab
  - diode.y -> xf.diode
  - xf.e -> e_split.u
  - xf.i -> i_split.u
  - e_split.y1 -> [pll.v, ba.e]
  - e_split.y2 -> bb.e
  - dc.udc -> [seq.udc, ca.udc, cb.udc, ba.udc, bb.udc, load.udc, e_udc.u2]
  - pll.eps -> seq.eps
  - seq.open -> pll.hold
  - seq.udc_ref_v -> e_udc.u1
  - seq.hold -> [agent.hold, running.u2]
  - p_load.y -> [load.p_w, i_ff.u1]
  - pll.vd -> [ca.ed, cb.ed, vd_lo.u]
  - pll.theta -> [ca.theta, cb.theta]
  - i_split.y1 -> [ca.i, ba.i]
  - i_split.y2 -> [cb.i, bb.i]
  - ca.m -> ba.m
  - cb.m -> bb.m
  - seq.pulses -> [ba.enable, bb.enable]
  - ba.u_ab -> u_ab.u1
  - bb.u_ab -> u_ab.u2
  - ba.diode -> diode.u1
  - bb.diode -> diode.u2
  - ba.i_dc -> i_dc.u1
  - bb.i_dc -> i_dc.u2
  - i_dc.y -> dc.i_in
  - load.i -> dc.i_load
  - speed.y -> train.speed_ref_kmh
  - grade.y -> train.gradient_permille
  # The sequencer scales the DC-link power after the ramp limiter, so that the load is zero when
  # the breaker opens; the train model itself sees full power (its speed change during a
  # sub-second neutral section is negligible).
  - one.y -> [train.power_scale, running.u1]
  - p_ramp.y -> p_seq.u1
  - seq.power_scale -> p_seq.u2
  - p_seq.y -> p_load.u1
  - aux.y -> p_load.u2
  - cat.u_rms_kv -> train.line_kv
  - table.y -> kw.u
  - train.p_dc_w -> train_w.u
  - kw.y -> p_sum.u1
  - train_w.y -> p_sum.u2
  - p_sum.y -> p_ramp.u
  - ca.iq -> iq.u1
  - cb.iq -> iq.u2
  - ca.id -> [extra.u1, id_diff.u1]
  - cb.id -> [extra.u2, id_diff.u2]
  - id_diff.y -> id_diff_avg.u
  - id_diff_avg.y -> [id_diff2.u1, id_diff2.u2]
  - id_diff2.y -> iq_ref.u
  - iq_ref.y -> e_iq.u2
  - iq.y -> e_iq.u1
  - e_udc.y -> e_run.u1
  - running.y -> e_run.u2
  - e_run.y -> e_avg.u
  - e_avg.y -> [notch.u, reward.e_udc]
  - notch.y -> err.u1
  - e_iq.y -> [iq_notch.u, reward.e_i]
  - iq_notch.y -> err.u2
  - err.y -> agent.error
  - vd_lo.y -> i_ff.u2
  - i_ff.y -> extra.u3
  - extra.y -> agent.extra
  - reward.r -> agent.reward
  - agent.action -> act.u
  - act.y1 -> [ca.u_drl, cb.u_drl]
  - act.y2 -> ca.u_qrl
  - act.y3 -> cb.u_qrl
log:
  file: runs/{name}-{scenario}.h5
  decimation: 5
  signals: [cat.u, cat.u_rms_kv, xf.i_primary, xf.i, dc.udc, seq.udc_ref_v, seq.state, seq.hold, ca.id, ca.iq, cb.id,
            cb.iq, pll.omega, p_load.y, train.speed_kmh, agent.action, agent.obs, reward.r]
metrics:                              # what blocksim metrics/compare measure (docs/metrics.md)
  signal: dc.udc                      # the controlled signal: the DC-link voltage
  reference: udc_ref_v                # its set-point U*, V
  reference_signal: seq.udc_ref_v     # U*(t) with the sequencer's restart ramp: compare's peak deviation and IAE
  hold: seq.hold                      # pulses blocked (neutral section, pre-charge): left out of them
  fundamental_hz: 50
  ripple_hz: 100                      # the single-phase rectifier's 2f ripple
  currents: {primary: xf.i_primary, winding 1: "xf.i[0]", winding 2: "xf.i[1]"}
  power_factor: {voltage: cat.u, current: xf.i_primary}
  labels: {signal: u_dc, symbol: U, reference: U*, unit: V}
plots:                                # blocksim plot LOG --preset NAME
  grid:
    description: grid voltage and primary current; u_dc with its reference and the settling band
    height: 6.2
    panels:
      - signals: [{signal: cat.u, label: "grid voltage {signal}", color: "#1f77b4"}]
        scale: 1.0e-3
        ylabel: grid voltage [kV]
        right:
          signals: [{signal: xf.i_primary, label: "primary current {signal}", color: "#d62728"}]
          ylabel: primary current [A]
      - signals: [{signal: dc.udc, label: "u_dc {signal}", color: "#2ca02c", width: 0.8}]
        tracking: true
        ylabel: u_dc [V]
  iq:
    description: the converters' q-axis currents
    height: 3.6
    panels:
      - signals: [ca.iq, cb.iq]
        ylabel: q-axis current [A]
training:
  agent: agent                        # the controllers.DRLAgent block
  scenario: scenarios/all_situation.yaml
  episodes: 24
  preset: study                       # TD3Config.study() (MathWorks rlTD3Agent values) or authors
  # TD3Config overrides of the study preset, for the warm start (docs/training.md, "The fine-tuning
  # settings"): the critic learns the warm-started controller's values for 80,000 updates before
  # the actor moves, with its targets updated every agent step (tau 0.02: the study's 0.005 every
  # 10 steps needs ~40 episodes to converge); the exploration is slowly varying (AR(1), 100 ms
  # correlation, std 0.01), without which the critic's action gradient points the wrong way; the
  # actor moves 5000x slower than the study's 1e-3, and the run's checkpoints are validated
  # (scripts/select_policy.py) because the improvement peaks after a few episodes. The actor is
  # linear, tanh(W o + b), the warm start's policy class (actor_hidden: []; the critics keep the
  # study's 64-32): the study's 64-32 actor improves for four episodes and then degrades
  # (docs/training.md, "A linear actor"); --from-scratch --preset study restores the study's actor
  config: {hidden: [64, 32], actor_hidden: [], actor_lr: 2.0e-7, actor_starts: 80000, explore_std: 0.01, explore_std_decay: 0.0,
           explore_correlation: 0.99, target_update_every: 1, tau: 0.02, smooth_std: 0.01, smooth_std_decay: 0.0}
  prioritized: true                   # PER (sum tree); false: uniform replay
  per: {alpha: 0.6, beta0: 0.4, eps: 1.0e-6, beta_updates: 500000}   # beta: beta0 -> 1 over this many updates
  chunk_agent_steps: 10               # agent steps per compiled chunk (the actor is written back after each)
  reward_scale: 1.0                   # the reward block's r (in [-108, 0]) times this is what TD3 sees
  terminate: {obs: 0, limit: 500}     # the episode ends when |U_dc* - u_dc| > 500 V (pulses released)
  terminal_reward: -1000              # added to the last (scaled) reward then: ~ the worst reward over 10 steps
  # the policy's observation normalisation (the statistics stored with it) and action scaling
  obs_names: [e_udc_v, e_iq_a, e_iq1_a, int_e_udc_vs, int_e_iq_as, int_e_iq1_as, id_a, id1_a, p_over_ed_a]
  obs_mean: [0, 0, 0, 0, 0, 0, 0, 0, 0]
  obs_std: [50, 50, 50, 2, 2, 2, 300, 300, 300]
  action_names: [u_drl_v, u_qrl_v, u_qrl1_v]
  action_scale: [1000, 1000, 1000]
  action_offset: [0, 0, 0]
  # warm start (blocksim train --from-scratch ignores it): the actor starts as tanh(K o), K the
  # PI loops' gains in the agent's terms (docs/training.md):
  #   U_dRL = Kc (kp_v e_udc + ki_v int e_udc + P/e_d - (id + id1)/2) + R (id + id1)/2
  #   U_qRL = -Kc_q e_iq - Ki_q int e_iq - w L id   (and U_qRL1 with e_iq1, id1)
  # ki_v = 8.5 A/(V s) and w L = 1.696 ohm are the PI's values, kp_v = 0.6 A/V (the PI's 0.54
  # gives a larger start-up overshoot here; docs/training.md); P/e_d is the load feed-forward
  # current per bridge; R = 0.15 ohm adds the windings' resistive drop, which the PI's d-axis
  # integrator removes and the agent's proportional d-axis term would not; Kc = 4 V/A,
  # Kc_q = 2 V/A and Ki_q = 150 V/(A s), retuned for the 1 kHz rate (the PI's 1.8 V/A and
  # 50 V/(A s) are tuned for 10 kHz; the scans in docs/training.md, "Warm start")
  init_linear:
    - [2.4, 0, 0, 34, 0, 0, -1.925, -1.925, 4]
    - [0, -2, 0, 0, -150, 0, -1.696, 0, 0]
    - [0, 0, -2, 0, 0, -150, 0, -1.696, 0]
environment:
  observation: [agent.obs]
  action: agent                       # a DRLAgent block (external mode) or an Inport block
  reward: reward.r
  period_s: ts_agent_s
  obs_mean: [0, 0, 0, 0, 0, 0, 0, 0, 0]
  obs_std: [50, 50, 50, 2, 2, 2, 300, 300, 300]
  reward_scale: 1.0
  terminate: {obs: 0, limit: 500}
  terminal_reward: -1000
