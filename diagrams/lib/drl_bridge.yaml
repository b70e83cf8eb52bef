# Measurement and modulation of one 4-quadrant converter under the DRL agent (docs/training.md):
#   i_alpha = i, i_beta from a SOGI at 50 Hz; (i_d, i_q) = Park(i_alpha, i_beta, theta_PLL)
#   u_d* = e_d - U_dRL        (the shared d-axis compensation)
#   u_q* = U_qRL              (this converter's q-axis voltage)
#   u_ab* = u_d* cos(theta) - u_q* sin(theta);  m = u_ab* / u_dc, limited to -1..1
# No PI and no decoupling term: the agent's actions replace them.
blocksim: 1
name: drl_bridge
ports:
  inputs: [i, theta, ed, udc, u_drl, u_qrl]
  outputs: [m, id, iq]
parameters:
  omega_rad_s: 100 * pi
  ts_s: 1.0e-4          # measurement and modulation sample period
blocks:
  sogi:   {type: grid.SOGI, params: {omega_rad_s: omega_rad_s}, sample_time: ts_s}
  park:   {type: grid.Park, sample_time: ts_s}
  ud:     {type: math.Sum, params: {signs: "+-"}, sample_time: ts_s}
  uq:     {type: math.Gain, params: {k: 1}, sample_time: ts_s}
  ipark:  {type: grid.InversePark, sample_time: ts_s}
  udc_lo: {type: math.Saturation, params: {lower: 100, upper: 1.0e9}, sample_time: ts_s}
  divide: {type: math.Product, params: {ops: "*/"}, sample_time: ts_s}
  m_lim:  {type: math.Saturation, params: {lower: -1, upper: 1}, sample_time: ts_s}
  beta_t: {type: sinks.Terminator}
connections:
  - in.i -> sogi.v
  - sogi.alpha -> park.alpha
  - sogi.beta -> park.beta
  - in.theta -> [park.theta, ipark.theta]
  - park.d -> out.id
  - park.q -> out.iq
  - in.ed -> ud.u1
  - in.u_drl -> ud.u2
  - in.u_qrl -> uq.u
  - ud.y -> ipark.d
  - uq.y -> ipark.q
  - ipark.alpha -> divide.u1
  - ipark.beta -> beta_t.u
  - in.udc -> udc_lo.u
  - udc_lo.y -> divide.u2
  - divide.y -> m_lim.u
  - m_lim.y -> out.m
