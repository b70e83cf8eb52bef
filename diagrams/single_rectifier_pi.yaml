# One 4-quadrant converter of a CRH5 power unit: catenary, one traction winding, one H-bridge
# (unipolar SPWM at 250 Hz) on a 3600 V DC link with the 100 Hz series filter, half of the
# train's power unit load, a SOGI-PLL, a neutral-section sequencer and classical dq-decoupled
# PI control (voltage loop and current loops). The dual version is dual_rectifier_pi.yaml. Parameters and their sources: docs/crh5.md; scenario files in
# scenarios/ set the track, speed, grid voltage and neutral sections (blocksim run --scenario NAME).
blocksim: 1
name: single_rectifier_pi
description: one CRH5 4QC under PI dq-decoupling control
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
  # control
  udc_ref_v: 3600
  ln_ctrl_h: 5.4e-3         # the controller's value of L_n (model mismatch: change ln_h only)
  kp_v: 0.54
  ki_v: 8.5
  kp_i: 1.8
  ki_i: 50
  id_max_a: 533
blocks:
  cat:    {type: supply.Catenary, params: {times_s: grid_times_s, kv_rms: grid_kv,
                                           dead_start_s: dead_start_s, dead_end_s: dead_end_s}}
  seq:    {type: supply.NeutralSectionSequencer, params: {dead_start_s: dead_start_s, dead_end_s: dead_end_s,
                                                          udc_ref_v: udc_ref_v, udc_ramp_v_s: udc_ramp_v_s},
           sample_time: ts_ctrl_s}
  xf:     {type: power.Transformer, params: {ratio: ratio, ln_h: ln_h, rn_ohm: rn_ohm}}
  pll:    {type: grid.SOGIPLL, params: {external_hold: level}, sample_time: ts_ctrl_s}
  vloop:  {type: subsystem, file: lib/voltage_loop.yaml,
           params: {kp_a_v: kp_v, ki_a_vs: ki_v, n_bridges: 1, id_max_a: id_max_a, ts_s: ts_ctrl_s}}
  ca:     {type: subsystem, file: lib/dq_current_loop.yaml,
           params: {kp_v_a: kp_i, ki_v_as: ki_i, ln_h: ln_ctrl_h, ts_s: ts_ctrl_s}}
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
connections:
  - cat.u -> xf.u_grid
  - seq.vcb -> xf.vcb
  - ba.u_ab -> xf.u_ab
  - ba.diode -> xf.diode
  - xf.e -> [pll.v, ba.e]
  - dc.udc -> [seq.udc, vloop.udc, ca.udc, ba.udc, load.udc]
  - pll.eps -> seq.eps
  - seq.open -> pll.hold
  - seq.udc_ref_v -> vloop.udc_ref
  - seq.hold -> [vloop.hold, ca.hold]
  - p_load.y -> [vloop.p_load, load.p_w]
  - pll.vd -> [vloop.ed, ca.ed]
  - pll.vq -> ca.eq
  - pll.theta -> ca.theta
  - vloop.id_ref -> ca.id_ref
  - xf.i -> [ca.i, ba.i]
  - ca.m -> ba.m
  - seq.pulses -> ba.enable
  - ba.i_dc -> dc.i_in
  - load.i -> dc.i_load
  - speed.y -> train.speed_ref_kmh
  - grade.y -> train.gradient_permille
  - one.y -> train.power_scale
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
log:
  file: runs/{name}-{scenario}.h5
  decimation: 5
  signals: [cat.u, cat.u_rms_kv, xf.i_primary, xf.i, dc.udc, seq.udc_ref_v, seq.state, seq.hold, ca.id, ca.iq,
            vloop.id_ref, pll.omega, p_load.y, train.speed_kmh]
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
