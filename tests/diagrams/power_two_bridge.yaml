# Two H-bridges (4QC A and B) on one DC link with the 100 Hz LC filter, both driven open loop by
# the same modulation m(t) = M cos(wt - delta), resistive load. The carriers are shifted by
# shift_a_deg / shift_b_deg (90 deg between them interleaves two unipolar bridges).
# Used by tests/test_power.py against solve_ivp of the same switched equations.
blocksim: 1
name: power_two_bridge
solver: {method: ode4, dt: 1.0e-5, stop_time: 0.2}
parameters:
  m_amp: 0.7122
  delta_rad: 0.3234
  r_load_ohm: 10.8
  udc0_v: 3600
  shift_a_deg: 0
  shift_b_deg: 90
  i0_a: 0
  i0_b: 0
blocks:
  cat:   {type: supply.Catenary, params: {kv_rms: [25.0]}}
  vcb:   {type: sources.Constant, params: {value: 1}}
  en:    {type: sources.Constant, params: {value: 1}}
  mod:   {type: sources.Sine, params: {amplitude: m_amp, frequency_hz: 50, phase_rad: "pi/2 - delta_rad"}}
  pwm_a: {type: power.SPWM, params: {shift_deg: shift_a_deg}, sample_time: 1.0e-5}
  pwm_b: {type: power.SPWM, params: {shift_deg: shift_b_deg}, sample_time: 1.0e-5}
  xf:    {type: power.Transformer, params: {i0_a: "[i0_a, i0_b]"}}
  hb_a:  {type: power.HBridge}
  hb_b:  {type: power.HBridge}
  uab:   {type: routing.Mux, params: {n_inputs: 2}}
  dio:   {type: routing.Mux, params: {n_inputs: 2}}
  idc:   {type: routing.Mux, params: {n_inputs: 2}}
  isp:   {type: routing.Demux, params: {n_outputs: 2}}
  esp:   {type: routing.Demux, params: {n_outputs: 2}}
  dc:    {type: power.DCLink, params: {filter: true, udc0_v: udc0_v}}
  load:  {type: math.Gain, params: {k: "1 / r_load_ohm"}}
connections:
  - cat.u -> xf.u_grid
  - vcb.y -> xf.vcb
  - hb_a.u_ab -> uab.u1
  - hb_b.u_ab -> uab.u2
  - uab.y -> xf.u_ab
  - hb_a.diode -> dio.u1
  - hb_b.diode -> dio.u2
  - dio.y -> xf.diode
  - xf.i -> isp.u
  - xf.e -> esp.u
  - mod.y -> pwm_a.m
  - mod.y -> pwm_b.m
  - pwm_a.gates -> hb_a.gates
  - pwm_b.gates -> hb_b.gates
  - en.y -> hb_a.enable
  - en.y -> hb_b.enable
  - isp.y1 -> hb_a.i
  - isp.y2 -> hb_b.i
  - esp.y1 -> hb_a.e
  - esp.y2 -> hb_b.e
  - dc.udc -> hb_a.udc
  - dc.udc -> hb_b.udc
  - hb_a.i_dc -> idc.u1
  - hb_b.i_dc -> idc.u2
  - idc.y -> dc.i_in
  - dc.udc -> load.u
  - load.y -> dc.i_load
log:
  signals: [xf.i, xf.i_primary, dc.udc, dc.i_filter, dc.u_c2, pwm_a.gates, pwm_b.gates]
