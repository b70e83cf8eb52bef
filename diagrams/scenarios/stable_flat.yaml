# Stable condition: flat track at 200 km/h, 27.5 kV. Start-up (PLL lock, pulse release, load ramp) in the first second.
blocksim_scenario: 1
name: stable_flat
description: flat track at 200 km/h, 27.5 kV
stop_time: 3.0
parameters: {grade_permille: [0.0], speed_kmh: [200.0], grid_kv: [27.5]}
segments:
  - {name: start-up, start: 0.0, end: 1.0, disturbance: 0.0}
  - {name: flat 200 km/h, start: 1.0, end: 3.0, disturbance: 1.0}
