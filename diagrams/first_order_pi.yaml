# A first-order plant under a discrete PI controller: the smallest closed loop with two rates.
blocksim: 1
name: first_order_pi
description: first-order plant 2/(0.1 s + 1) under a discrete PI controller at 1 kHz
solver: {method: ode4, dt: 1.0e-4, stop_time: 0.6}
parameters:
  plant_gain: 2.0      # steady-state gain of the plant
  tau_s: 0.1           # its time constant
  ts_s: 1.0e-3         # the controller's period
blocks:
  ref:   {type: sources.Step, params: {step_time: 0.1, final: 1.0}}
  err:   {type: math.Sum, params: {signs: "+-"}}
  pi:    {type: discrete.PID, params: {kp: 2.0, ki: 40.0, upper: 5, lower: -5, anti_windup: clamping},
          sample_time: ts_s}
  plant: {type: continuous.TransferFunction, params: {num: [plant_gain], den: [tau_s, 1]}}
connections:
  - ref.y -> err.u1
  - plant.y -> err.u2
  - err.y -> pi.e
  - pi.u -> plant.u
log:
  file: runs/{name}.h5
  signals: [ref.y, plant.y, pi.u]
