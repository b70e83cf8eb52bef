# One CRH5 4-quadrant converter (the plant of single_rectifier_pi.yaml, unchanged) under one
# TD3 agent that replaces its voltage loop and both current PIs: every 1 ms it observes the
# DC-link voltage error, the q-axis current error, their integrals, the d-axis current and P/e_d,
# the power demand over the grid voltage's d component (6 numbers) and acts with U_dRL (u_d* = e_d - U_dRL) and U_qRL (u_q* = U_qRL). The dual
# version, and the reasons for each choice, are in dual_rectifier_drl.yaml and docs/training.md.
blocksim: 1
name: single_rectifier_drl
description: one CRH5 4QC under a TD3 agent (replaces every PI)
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
  load_share: 0.5           # this converter carries half of the power unit's load
  p_aux_w: 50.0e3           # auxiliary load of the power unit, always on (it drains the link in a neutral section)
  use_power_table: 0        # 1: the load follows power_table_kw instead of the train model
  table_times_s: [0.0, 1.0]
  table_kw: [0.0, 0.0]
  # plant
  ratio: 25000 / 1770
  ln_h: 5.4e-3
  rn_ohm: 0.15
  cd_f: 3.0e-3              # half of the power unit's support capacitor
  filter_on: true
  udc0_v: 3600
  chopper_on_v: 4000        # braking chopper (CHF) threshold
  udc_min_load_v: 2800      # below this the traction inverter derates: its power falls with the voltage
  # control: one agent for the voltage loop and both current loops
  udc_ref_v: 3600
  ts_agent_s: 1.0e-3        # the agent acts every 1 ms
  shaped_reward: 1          # 1: the study's shaped reward; 0: the unified one
blocks:
  cat:    {type: supply.Catenary, params: {times_s: grid_times_s, kv_rms: grid_kv,
                                           dead_start_s: dead_start_s, dead_end_s: dead_end_s}}
  seq:    {type: supply.NeutralSectionSequencer, params: {dead_start_s: dead_start_s, dead_end_s: dead_end_s,
                                                          udc_ref_v: udc_ref_v, udc_ramp_v_s: udc_ramp_v_s},
           sample_time: ts_ctrl_s}
  xf:     {type: power.Transformer, params: {ratio: ratio, ln_h: ln_h, rn_ohm: rn_ohm}}
  pll:    {type: grid.SOGIPLL, params: {external_hold: level}, sample_time: ts_ctrl_s}
  ba:     {type: subsystem, file: lib/bridge_switching.yaml, params: {shift_deg: 0, dt_s: dt_s}}
  dc:     {type: power.DCLink, params: {cd_f: cd_f, filter: filter_on, udc0_v: udc0_v, chopper_on_v: chopper_on_v, l2_h: 2 * 0.84e-3, c2_f: 1.5e-3}}
  speed:  {type: sources.PiecewiseLinear, params: {times: speed_times_s, values: speed_kmh}, sample_time: ts_ctrl_s}
  grade:  {type: sources.PiecewiseLinear, params: {times: grade_times_s, values: grade_permille}, sample_time: ts_ctrl_s}
  train:  {type: traction.TrainModel, params: {v0_kmh: v0_kmh}}
  table:  {type: sources.PiecewiseLinear, params: {times: table_times_s, values: table_kw}, sample_time: ts_ctrl_s}
  kw:     {type: math.Gain, params: {k: 1000 * use_power_table * load_share}, sample_time: ts_ctrl_s}
  train_w: {type: math.Gain, params: {k: (1 - use_power_table) * load_share}, sample_time: ts_ctrl_s}
  one:    {type: sources.Constant, params: {value: 1}}
  aux:    {type: sources.Constant, params: {value: p_aux_w}}
  p_sum:  {type: math.Sum, params: {signs: "++"}, sample_time: ts_ctrl_s}
  share:  {type: math.Gain, params: {k: load_share}}
  p_ramp: {type: math.RateLimiter, params: {rising_per_s: load_share * p_rate_w_s, falling_per_s: -load_share * p_rate_w_s},
           sample_time: ts_ctrl_s}
  p_seq:  {type: math.Product, params: {ops: "**"}, sample_time: ts_ctrl_s}
  p_load: {type: math.Sum, params: {signs: "++"}, sample_time: ts_ctrl_s}
  load:   {type: traction.ConstantPowerLoad, params: {udc_min_v: udc_min_load_v}}
  ca:     {type: subsystem, file: lib/drl_bridge.yaml, params: {ts_s: ts_ctrl_s}}
  # the agent: observation [e_udc, e_iq, their integrals, i_d, P/e_d], actions [U_dRL, U_qRL]
  # the voltage error averaged over the agent's period before the agent samples it: sampled
  # at 1 kHz without it, the switching ripple aliases into a mean offset of 1 to 3 V that the
  # integral term then holds in place (docs/training.md, "Anti-aliasing"). The error is zeroed
  # while the pulses are held, so that the average starts from zero at a restart as the agent's
  # integrals do.
  e_udc:  {type: math.Sum, params: {signs: "+-"}, sample_time: ts_ctrl_s}
  running: {type: math.Sum, params: {signs: "+-"}, sample_time: ts_ctrl_s}
  e_run:  {type: math.Product, params: {ops: "**"}, sample_time: ts_ctrl_s}
  e_avg:  {type: discrete.TransferFunction, sample_time: ts_ctrl_s,
           params: {num: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1], den: [1, 0, 0, 0, 0, 0, 0, 0, 0, 0]}}
  e_iq:   {type: math.Gain, params: {k: -1}, sample_time: ts_agent_s}
  err:    {type: routing.Mux, params: {n_inputs: 2}}
  extra:  {type: routing.Mux, params: {n_inputs: 2}}
  # P/e_d, the load current the PI's feed-forward divides out (e_d floored at 1 kV: it is 0 in a neutral section)
  vd_lo:  {type: math.Saturation, params: {lower: 1000, upper: 1.0e9}, sample_time: ts_agent_s}
  i_ff:   {type: math.Product, params: {ops: "*/"}, sample_time: ts_agent_s}
  reward: {type: controllers.Reward, params: {shaped: shaped_reward}, sample_time: ts_agent_s}
  agent:  {type: controllers.DRLAgent, params: {policy: policies/single_rectifier_drl.npz, n_extra: 2, hold: level,
                                                integral_limit: 50, record_steps: 1000},
           sample_time: ts_agent_s}
  act:    {type: routing.Demux, params: {n_outputs: 2}}
connections:
  - cat.u -> xf.u_grid
  - seq.vcb -> xf.vcb
  - ba.u_ab -> xf.u_ab
  - ba.diode -> xf.diode
  - xf.e -> [pll.v, ba.e]
  - dc.udc -> [seq.udc, ca.udc, ba.udc, load.udc, e_udc.u2]
  - pll.eps -> seq.eps
  - seq.open -> pll.hold
  - seq.udc_ref_v -> e_udc.u1
  - seq.hold -> [agent.hold, running.u2]
  - p_load.y -> [load.p_w, i_ff.u1]
  - pll.vd -> [ca.ed, vd_lo.u]
  - pll.theta -> ca.theta
  - xf.i -> [ca.i, ba.i]
  - ca.m -> ba.m
  - seq.pulses -> ba.enable
  - ba.i_dc -> dc.i_in
  - load.i -> dc.i_load
  - speed.y -> train.speed_ref_kmh
  - grade.y -> train.gradient_permille
  - one.y -> [train.power_scale, running.u1]
  - p_ramp.y -> p_seq.u1
  - seq.power_scale -> p_seq.u2
  - p_seq.y -> p_load.u1
  - aux.y -> share.u
  - share.y -> p_load.u2
  - cat.u_rms_kv -> train.line_kv
  - table.y -> kw.u
  - train.p_dc_w -> train_w.u
  - kw.y -> p_sum.u1
  - train_w.y -> p_sum.u2
  - p_sum.y -> p_ramp.u
  - ca.iq -> e_iq.u
  - e_udc.y -> e_run.u1
  - running.y -> e_run.u2
  - e_run.y -> e_avg.u
  - e_avg.y -> [err.u1, reward.e_udc]
  - e_iq.y -> [err.u2, reward.e_i]
  - err.y -> agent.error
  - ca.id -> extra.u1
  - vd_lo.y -> i_ff.u2
  - i_ff.y -> extra.u2
  - extra.y -> agent.extra
  - reward.r -> agent.reward
  - agent.action -> act.u
  - act.y1 -> ca.u_drl
  - act.y2 -> ca.u_qrl
log:
  file: runs/{name}-{scenario}.h5
  decimation: 5
  signals: [cat.u, cat.u_rms_kv, xf.i_primary, xf.i, dc.udc, seq.udc_ref_v, seq.state, seq.hold, ca.id, ca.iq,
            pll.omega, p_load.y, train.speed_kmh, agent.action, agent.obs, reward.r]
metrics:                              # what blocksim metrics/compare measure (docs/metrics.md)
  signal: dc.udc                      # the controlled signal: the DC-link voltage
  reference: udc_ref_v                # its set-point U*, V
  reference_signal: seq.udc_ref_v     # U*(t) with the sequencer's restart ramp: compare's peak deviation and IAE
  hold: seq.hold                      # pulses blocked (neutral section, pre-charge): left out of them
  fundamental_hz: 50
  ripple_hz: 100                      # the single-phase rectifier's 2f ripple
  currents: {primary: xf.i_primary, winding 1: xf.i}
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
      - signals: [ca.iq]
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
  # study's 64-32; docs/training.md, "A linear actor"); --from-scratch --preset study restores the study's actor
  config: {hidden: [64, 32], actor_hidden: [], actor_lr: 2.0e-7, actor_starts: 80000, explore_std: 0.01, explore_std_decay: 0.0,
           explore_correlation: 0.99, target_update_every: 1, tau: 0.02, smooth_std: 0.01, smooth_std_decay: 0.0}
  prioritized: true                   # PER (sum tree); false: uniform replay
  per: {alpha: 0.6, beta0: 0.4, eps: 1.0e-6, beta_updates: 500000}   # beta: beta0 -> 1 over this many updates
  chunk_agent_steps: 10               # agent steps per compiled chunk (the actor is written back after each)
  reward_scale: 1.0                   # the reward block's r (in [-108, 0]) times this is what TD3 sees
  terminate: {obs: 0, limit: 500}     # the episode ends when |U_dc* - u_dc| > 500 V (pulses released)
  terminal_reward: -1000              # added to the last (scaled) reward then: ~ the worst reward over 10 steps
  # the policy's observation normalisation (the statistics stored with it) and action scaling
  obs_names: [e_udc_v, e_iq_a, int_e_udc_vs, int_e_iq_as, id_a, p_over_ed_a]
  obs_mean: [0, 0, 0, 0, 0, 0]
  obs_std: [50, 50, 2, 2, 300, 300]
  action_names: [u_drl_v, u_qrl_v]
  action_scale: [1000, 1000]
  action_offset: [0, 0]
  # warm start (blocksim train --from-scratch ignores it): the PI loops' gains in the agent's terms
  # (docs/training.md): U_dRL = Kc (kp_v e_udc + ki_v int e_udc + 2 P/e_d - id) + R id, U_qRL = -Kc e_iq - Ki int e_iq - w L id
  # with the dual diagram's values (Kc = 4 V/A retuned for 1 kHz, R = 0.15 ohm)
  init_linear:
    - [2.16, 0, 34, 0, -3.85, 8]
    - [0, -4, 0, -50, -1.696, 0]
environment:
  observation: [agent.obs]
  action: agent                       # a DRLAgent block (external mode) or an Inport block
  reward: reward.r
  period_s: ts_agent_s
  obs_mean: [0, 0, 0, 0, 0, 0]
  obs_std: [50, 50, 2, 2, 300, 300]
  reward_scale: 1.0
  terminate: {obs: 0, limit: 500}
  terminal_reward: -1000
