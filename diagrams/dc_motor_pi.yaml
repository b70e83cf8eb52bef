# Speed control of a separately excited DC motor: continuous plant, discrete PI at 1 kHz with
# output limits and anti-windup, a speed-reference step and a load-torque step.
blocksim: 1
name: dc_motor_pi
description: DC motor speed loop, discrete PI (1 kHz) around a continuous electromechanical plant
solver: {method: ode4, dt: 1.0e-5, stop_time: 2.0}
parameters:
  ra_ohm: 0.5          # armature resistance
  la_h: 1.5e-3         # armature inductance
  ke_vs: 0.8           # back-EMF and torque constant (V s/rad = N m/A)
  j_kgm2: 0.05         # rotor inertia
  b_nms: 0.01          # viscous friction
  speed_ref_rad_s: 100
  u_max_v: 120
  ts_s: 1.0e-3         # controller period
blocks:
  ref:    {type: sources.Step, params: {step_time: 0.1, initial: 0, final: speed_ref_rad_s}}
  load:   {type: sources.Step, params: {step_time: 1.0, initial: 0, final: 20}}
  ctrl:   {type: subsystem, file: lib/pi_controller.yaml,
           params: {kp: 1.5, ki: 30, u_max: u_max_v, ts: ts_s}}
  motor:  {type: subsystem, file: lib/dc_motor.yaml,
           params: {ra: ra_ohm, la: la_h, ke: ke_vs, j: j_kgm2, b: b_nms}}
connections:
  - ref.y -> ctrl.ref
  - motor.speed -> ctrl.meas
  - ctrl.u -> motor.voltage
  - load.y -> motor.load_torque
log:
  file: runs/{name}.h5
  signals: [ref.y, motor.speed, motor/current.y, ctrl.u]
  decimation: 10
metrics:                       # what blocksim metrics/compare measure (docs/metrics.md)
  signal: motor.speed          # the controlled signal
  reference: speed_ref_rad_s   # its set-point after the step
  reference_signal: ref.y      # the step itself: compare's peak deviation and IAE follow it
  fundamental_hz: 10           # no periodic signal here: the steady-state window is the last
  ripple_hz: 10                #   `cycles` periods of 0.1 s, in whole periods of 0.1 s
  cycles: 2
  average_s: 0                 # no ripple to average out: settle on the raw samples
  segments:
    - {name: speed step, start: 0.0, end: 1.0, disturbance: 0.1}
    - {name: load step, start: 1.0, end: 2.0, disturbance: 1.0}
  labels: {signal: speed, symbol: w, reference: w*, unit: rad/s}
plots:                         # blocksim plot LOG --preset NAME
  speed:
    description: speed with its reference and settling band; armature current and voltage
    panels:
      - signals: [motor.speed, {signal: ref.y, label: reference ref.y}]
        tracking: true
        ylabel: speed [rad/s]
      - signals: [{signal: motor/current.y, label: armature current, color: "#d62728"}]
        ylabel: armature current [A]
        right:
          signals: [{signal: ctrl.u, label: armature voltage, color: "#1f77b4"}]
          ylabel: armature voltage [V]
