# RC low-pass charged by a 1 V step at t = 0: v' = (u - v) / (R C). Reference: v = 1 - exp(-t/RC).
blocksim: 1
name: rc_step
solver: {method: ode4, dt: 1.0e-5, stop_time: 5.0e-3}
parameters: {r_ohm: 1000.0, c_f: 1.0e-6}
blocks:
  u:   {type: sources.Step, params: {step_time: 0.0, initial: 0.0, final: 1.0}}
  err: {type: math.Sum, params: {signs: "+-"}}
  inv_tau: {type: math.Gain, params: {k: 1 / (r_ohm * c_f)}}
  v:   {type: continuous.Integrator, params: {initial: 0.0}}
connections:
  - u.y -> err.u1
  - v.y -> err.u2
  - err.y -> inv_tau.u
  - inv_tau.y -> v.u
log: {signals: [v.y], decimation: 5}
