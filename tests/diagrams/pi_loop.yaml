# Discrete PI (kp 2, ki 5) around 0.1/(z - 0.9) at 1 kHz, unit step. Reference: scipy.signal.dlsim.
blocksim: 1
name: pi_loop
solver: {method: ode4, dt: 1.0e-3, stop_time: 2.0}
blocks:
  ref:   {type: sources.Constant, params: {value: 1.0}}
  err:   {type: math.Sum, params: {signs: "+-"}}
  pi:    {type: discrete.PID, params: {kp: 2.0, ki: 5.0}, sample_time: 1.0e-3}
  plant: {type: discrete.TransferFunction, params: {num: [0.1], den: [1, -0.9]}}
connections:
  - ref.y -> err.u1
  - plant.y -> err.u2
  - err.y -> pi.e
  - pi.u -> plant.u
log: {signals: [plant.y, pi.u]}
