# One H-bridge rectifier driven open loop by a fixed modulation m(t) = M cos(wt - delta), resistive load.
# Used by tests/test_power.py against solve_ivp of the same switched equations.
blocksim: 1
name: open_loop_rectifier
solver: {method: ode4, dt: 1.0e-5, stop_time: 0.2}
parameters:
  m_amp: 0.7122
  delta_rad: 0.3234
  r_load_ohm: 21.6
  udc0_v: 3600
  filter_on: false
  shift_deg: 0
blocks:
  cat:  {type: supply.Catenary, params: {kv_rms: [25.0]}}
  vcb:  {type: sources.Constant, params: {value: 1}}
  en:   {type: sources.Constant, params: {value: 1}}
  mod:  {type: sources.Sine, params: {amplitude: m_amp, frequency_hz: 50, phase_rad: "pi/2 - delta_rad"}}
  pwm:  {type: power.SPWM, params: {shift_deg: shift_deg}, sample_time: 1.0e-5}
  xf:   {type: power.Transformer}
  hb:   {type: power.HBridge}
  dc:   {type: power.DCLink, params: {filter: filter_on, udc0_v: udc0_v}}
  load: {type: math.Gain, params: {k: "1 / r_load_ohm"}}
connections:
  - cat.u -> xf.u_grid
  - vcb.y -> xf.vcb
  - hb.u_ab -> xf.u_ab
  - hb.diode -> xf.diode
  - mod.y -> pwm.m
  - pwm.gates -> hb.gates
  - en.y -> hb.enable
  - xf.i -> hb.i
  - xf.e -> hb.e
  - dc.udc -> hb.udc
  - hb.i_dc -> dc.i_in
  - dc.udc -> load.u
  - load.y -> dc.i_load
log:
  signals: [xf.i, dc.udc, pwm.gates, xf.e]
