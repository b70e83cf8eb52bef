# DC motor: L di/dt = v - R i - ke w,  J dw/dt = ke i - b w - T_load.
blocksim: 1
name: dc_motor
ports:
  inputs: [voltage, load_torque]
  outputs: [speed]
parameters: {ra: 0.5, la: 1.5e-3, ke: 0.8, j: 0.05, b: 0.01}
blocks:
  v_sum:   {type: math.Sum, params: {signs: "+--"}}
  r_drop:  {type: math.Gain, params: {k: ra}}
  emf:     {type: math.Gain, params: {k: ke}}
  di:      {type: math.Gain, params: {k: 1 / la}}
  current: {type: continuous.Integrator}
  torque:  {type: math.Gain, params: {k: ke}}
  t_sum:   {type: math.Sum, params: {signs: "+--"}}
  friction: {type: math.Gain, params: {k: b}}
  dw:      {type: math.Gain, params: {k: 1 / j}}
  speed:   {type: continuous.Integrator}
connections:
  - in.voltage -> v_sum.u1
  - current.y -> [r_drop.u, torque.u]
  - r_drop.y -> v_sum.u2
  - speed.y -> [emf.u, friction.u, out.speed]
  - emf.y -> v_sum.u3
  - v_sum.y -> di.u
  - di.y -> current.u
  - torque.y -> t_sum.u1
  - friction.y -> t_sum.u2
  - in.load_torque -> t_sum.u3
  - t_sum.y -> dw.u
  - dw.y -> speed.u
