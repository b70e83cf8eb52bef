# Benchmark diagram (benchmarks/bench_pi.py): a discrete PI controller around a first-order
# discrete plant at 1 kHz, unit step reference (a constant 1 from t = 0), logging the plant
# output and the control signal at every step.
#   e = 1 - y;  u = 2 e + I;  I(k+1) = I(k) + T * 5 e;  y(k+1) = 0.9 y(k) + 0.1 u(k)
blocksim: 1
name: pi_loop
solver: {method: ode4, dt: 1.0e-3, stop_time: 100.0}
blocks:
  ref: {type: sources.Constant, params: {value: 1.0}}
  err: {type: math.Sum, params: {signs: "+-"}}
  pi: {type: discrete.PID, params: {kp: 2, ki: 5}, sample_time: 1.0e-3}
  plant: {type: discrete.TransferFunction, params: {num: [0.1], den: [1, -0.9]}}
connections:
  - ref.y -> err.u1
  - plant.y -> err.u2
  - err.y -> pi.e
  - pi.u -> plant.u
log: {signals: [plant.y, pi.u]}
