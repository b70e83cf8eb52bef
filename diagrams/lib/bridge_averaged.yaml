# One 4-quadrant converter, averaged model: u_ab = m udc, i_dc = m i (same ports as bridge_switching.yaml).
blocksim: 1
name: bridge_averaged
ports:
  inputs: [m, enable, i, e, udc]
  outputs: [u_ab, i_dc, diode]
parameters:
  f_carrier_hz: 250     # unused here; kept so that both bridge files take the same parameters
  shift_deg: 0
  dt_s: 1.0e-5
blocks:
  hb: {type: power.AveragedHBridge}
connections:
  - in.m -> hb.m
  - in.enable -> hb.enable
  - in.i -> hb.i
  - in.e -> hb.e
  - in.udc -> hb.udc
  - hb.u_ab -> out.u_ab
  - hb.i_dc -> out.i_dc
  - hb.diode -> out.diode
