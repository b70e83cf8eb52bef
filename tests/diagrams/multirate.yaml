# A 7 Hz sine (continuous) sampled every 10 ms by a ZOH; a slow counter (delay loop at 5 ms)
# read by a base-rate gain. Reference: hand-computed samples.
blocksim: 1
name: multirate
solver: {method: ode4, dt: 1.0e-3, stop_time: 0.2}
blocks:
  sine: {type: sources.Sine, params: {amplitude: 1.0, frequency_hz: 7.0}}
  zoh:  {type: discrete.ZeroOrderHold, sample_time: 1.0e-2}
  one:  {type: sources.Constant, params: {value: 1.0}}
  acc:  {type: math.Sum, params: {signs: "++"}, sample_time: 5.0e-3}
  dly:  {type: discrete.UnitDelay, sample_time: 5.0e-3}
  fast: {type: math.Gain, params: {k: 3.0}, sample_time: 1.0e-3}
connections:
  - sine.y -> zoh.u
  - one.y -> acc.u1
  - dly.y -> acc.u2
  - acc.y -> [dly.u, fast.u]
log: {signals: [sine.y, zoh.y, acc.y, fast.y]}
