# dq-decoupled current control of one 4-quadrant converter (docs/crh5.md, "Control and its tuning"):
#   i_alpha = i, i_beta from a SOGI at 50 Hz; (i_d, i_q) = Park(i_alpha, i_beta, theta_PLL)
#   u_d* = e_d + w L i_q - PI_d(i_d* - i_d)        (= e_nd - U_dRL)
#   u_q* = e_q - w L i_d - PI_q(i_q* - i_q)        (= e_nq - U_qRL), i_q* = 0
#   u_ab* = u_d* cos(theta) - u_q* sin(theta);  m = u_ab* / u_dc, limited to -1..1
# Both PIs hold (reset) while 'hold' is 1 (pulses blocked).
blocksim: 1
name: dq_current_loop
ports:
  inputs: [i, theta, ed, eq, udc, id_ref, hold]
  outputs: [m, id, iq]
parameters:
  kp_v_a: 1.8           # current PI gain, V/A
  ki_v_as: 50           # current PI integral gain, V/(A s)
  ln_h: 5.4e-3          # leakage inductance used in the decoupling terms
  omega_rad_s: 100 * pi
  u_pi_max_v: 1500      # limit of each current PI's output
  ts_s: 1.0e-4          # controller sample period
blocks:
  sogi:   {type: grid.SOGI, params: {omega_rad_s: omega_rad_s}, sample_time: ts_s}
  park:   {type: grid.Park, sample_time: ts_s}
  err_d:  {type: math.Sum, params: {signs: "+-"}, sample_time: ts_s}
  err_q:  {type: math.Gain, params: {k: -1}, sample_time: ts_s}
  pi_d:   {type: discrete.PID, params: {kp: kp_v_a, ki: ki_v_as, upper: u_pi_max_v, lower: -u_pi_max_v,
                                        anti_windup: clamping, external_reset: level}, sample_time: ts_s}
  pi_q:   {type: discrete.PID, params: {kp: kp_v_a, ki: ki_v_as, upper: u_pi_max_v, lower: -u_pi_max_v,
                                        anti_windup: clamping, external_reset: level}, sample_time: ts_s}
  wl_iq:  {type: math.Gain, params: {k: omega_rad_s * ln_h}, sample_time: ts_s}
  wl_id:  {type: math.Gain, params: {k: omega_rad_s * ln_h}, sample_time: ts_s}
  ud:     {type: math.Sum, params: {signs: "++-"}, sample_time: ts_s}
  uq:     {type: math.Sum, params: {signs: "+--"}, sample_time: ts_s}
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
  - in.id_ref -> err_d.u1
  - park.d -> [err_d.u2, wl_id.u, out.id]
  - park.q -> [err_q.u, wl_iq.u, out.iq]
  - err_d.y -> pi_d.e
  - err_q.y -> pi_q.e
  - in.hold -> [pi_d.reset, pi_q.reset]
  - in.ed -> ud.u1
  - wl_iq.y -> ud.u2
  - pi_d.u -> ud.u3
  - in.eq -> uq.u1
  - wl_id.y -> uq.u2
  - pi_q.u -> uq.u3
  - ud.y -> ipark.d
  - uq.y -> ipark.q
  - ipark.alpha -> divide.u1
  - ipark.beta -> beta_t.u
  - in.udc -> udc_lo.u
  - udc_lo.y -> divide.u2
  - divide.y -> m_lim.u
  - m_lim.y -> out.m
