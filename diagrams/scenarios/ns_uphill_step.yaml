# Neutral-section passing on uphill track (20 per mille) at 200 km/h, restarted the way the
# study's PI baseline is: the voltage reference steps back to 3600 V when the pulses are
# released (no ramp), so the voltage loop starts from the full sag at once.
blocksim_scenario: 1
name: ns_uphill_step
description: neutral section on uphill track, reference stepped (not ramped) at the restart
stop_time: 5.0
parameters:
  grade_permille: [20.0]
  udc_ramp_v_s: 1.0e9
  dead_start_s: [2.0]
  dead_end_s: [2.4]
segments:
  - {name: start-up, start: 0.0, end: 1.4, disturbance: 0.0}
  - {name: neutral section, start: 1.4, end: 2.45, disturbance: 1.4}
  - {name: restart, start: 2.45, end: 5.0, disturbance: 2.45}
