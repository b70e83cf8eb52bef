# A sampled PI speed controller: error, discrete PID (kd = 0) with limits and clamping anti-windup.
blocksim: 1
name: pi_controller
ports:
  inputs: [ref, meas]
  outputs: [u]
parameters:
  kp: 1.0
  ki: 10.0
  u_max: 100.0
  ts: 1.0e-3
blocks:
  err: {type: math.Sum, params: {signs: "+-"}, sample_time: ts}
  pi:  {type: discrete.PID, params: {kp: kp, ki: ki, upper: u_max, lower: -u_max, anti_windup: clamping},
        sample_time: ts}
connections:
  - in.ref -> err.u1
  - in.meas -> err.u2
  - err.y -> pi.e
  - pi.u -> out.u
