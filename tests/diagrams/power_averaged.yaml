# One averaged H-bridge (power.AveragedHBridge: u_ab = m u_dc, i_dc = m i) driven open loop by
# m(t) = M cos(wt - delta), on a DC link without the LC filter, with a constant-current load.
# A very large cd_f holds u_dc practically constant (phasor checks); the default 6 mF with
# i_load_a = P/Udc gives the 100 Hz ripple. Used by tests/test_power.py.
blocksim: 1
name: power_averaged
solver: {method: ode4, dt: 1.0e-5, stop_time: 0.3}
parameters:
  kv_rms: 25.0
  m_amp: 0.7122
  delta_rad: 0.3234
  udc0_v: 3600
  cd_f: 6.0e-3
  i_load_a: 0
  i0_a: 0
blocks:
  cat:  {type: supply.Catenary, params: {kv_rms: [kv_rms]}}
  vcb:  {type: sources.Constant, params: {value: 1}}
  en:   {type: sources.Constant, params: {value: 1}}
  mod:  {type: sources.Sine, params: {amplitude: m_amp, frequency_hz: 50, phase_rad: "pi/2 - delta_rad"}}
  xf:   {type: power.Transformer, params: {i0_a: i0_a}}
  hb:   {type: power.AveragedHBridge}
  dc:   {type: power.DCLink, params: {filter: false, udc0_v: udc0_v, cd_f: cd_f}}
  load: {type: sources.Constant, params: {value: i_load_a}}
connections:
  - cat.u -> xf.u_grid
  - vcb.y -> xf.vcb
  - hb.u_ab -> xf.u_ab
  - hb.diode -> xf.diode
  - mod.y -> hb.m
  - en.y -> hb.enable
  - xf.i -> hb.i
  - xf.e -> hb.e
  - dc.udc -> hb.udc
  - hb.i_dc -> dc.i_in
  - load.y -> dc.i_load
log:
  signals: [xf.i, xf.e, dc.udc, hb.u_ab]
