# Neutral-section passing on uphill track (20 per mille) at 200 km/h: load ramp-down, pulses
# blocked and breaker open for the dead section (0.4 s), re-close, PLL lock, pulse release,
# reference ramp from the sagged DC voltage, load ramp-up.
blocksim_scenario: 1
name: ns_uphill
description: neutral section on uphill track (20 per mille), 200 km/h
stop_time: 5.0
parameters:
  grade_permille: [20.0]
  dead_start_s: [2.0]
  dead_end_s: [2.4]
segments:
  - {name: start-up, start: 0.0, end: 1.4, disturbance: 0.0}
  - {name: neutral section, start: 1.4, end: 2.45, disturbance: 1.4}
  - {name: restart, start: 2.45, end: 5.0, disturbance: 2.45}
