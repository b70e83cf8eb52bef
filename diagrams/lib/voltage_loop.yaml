# DC-link voltage loop shared by the converters of one DC link (docs/crh5.md, "Control and its tuning"):
#   i_d* = PI_v(U_dc* - u_dc) + i_d,ff,  i_d,ff = 2 P_load / (N e_d)  (N converters share the load)
#   limited to +-id_max_a; the PI holds (reset) while 'hold' is 1.
blocksim: 1
name: voltage_loop
ports:
  inputs: [udc, udc_ref, p_load, ed, hold]
  outputs: [id_ref]
parameters:
  kp_a_v: 0.54          # voltage PI gain, A/V
  ki_a_vs: 8.5          # voltage PI integral gain, A/(V s)
  n_bridges: 2
  id_max_a: 533         # peak current limit per converter (377 A rms)
  ts_s: 1.0e-4
blocks:
  err:   {type: math.Sum, params: {signs: "+-"}, sample_time: ts_s}
  pi_v:  {type: discrete.PID, params: {kp: kp_a_v, ki: ki_a_vs, upper: id_max_a, lower: -id_max_a,
                                       anti_windup: clamping, external_reset: level}, sample_time: ts_s}
  share: {type: math.Gain, params: {k: 2 / n_bridges}, sample_time: ts_s}
  ed_lo: {type: math.Saturation, params: {lower: 100, upper: 1.0e9}, sample_time: ts_s}
  ff:    {type: math.Product, params: {ops: "*/"}, sample_time: ts_s}
  sum:   {type: math.Sum, params: {signs: "++"}, sample_time: ts_s}
  lim:   {type: math.Saturation, params: {lower: -id_max_a, upper: id_max_a}, sample_time: ts_s}
connections:
  - in.udc_ref -> err.u1
  - in.udc -> err.u2
  - err.y -> pi_v.e
  - in.hold -> pi_v.reset
  - in.p_load -> share.u
  - share.y -> ff.u1
  - in.ed -> ed_lo.u
  - ed_lo.y -> ff.u2
  - pi_v.u -> sum.u1
  - ff.y -> sum.u2
  - sum.y -> lim.u
  - lim.y -> out.id_ref
