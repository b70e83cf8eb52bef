# One 4-quadrant converter, switching model: unipolar SPWM (sampled at the base step) driving an
# H-bridge. Swap for bridge_averaged.yaml (same ports) to drop the carrier harmonics.
blocksim: 1
name: bridge_switching
ports:
  inputs: [m, enable, i, e, udc]
  outputs: [u_ab, i_dc, diode]
parameters:
  f_carrier_hz: 250
  shift_deg: 0          # carrier phase shift; 90 deg between two interleaved unipolar bridges
  dt_s: 1.0e-5          # the diagram's base step: the PWM is sampled at it
  pwm_interpolate: 1    # 1: PWM edges placed inside the step (power.SPWM interpolate: docs/crh5.md); 0: on the step grid
blocks:
  pwm: {type: power.SPWM, params: {f_carrier_hz: f_carrier_hz, shift_deg: shift_deg, mode: unipolar, interpolate: pwm_interpolate}, sample_time: dt_s}
  hb:  {type: power.HBridge}
connections:
  - in.m -> pwm.m
  - pwm.gates -> hb.gates
  - in.enable -> hb.enable
  - in.i -> hb.i
  - in.e -> hb.e
  - in.udc -> hb.udc
  - hb.u_ab -> out.u_ab
  - hb.i_dc -> out.i_dc
  - hb.diode -> out.diode
