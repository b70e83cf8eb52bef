# Extreme load: demand 0 -> 275 km/h in 5 s on +30 per mille, then back to rest on -30 per
# mille (the train cannot follow: traction and braking at their power limits).
blocksim_scenario: 1
name: extreme_load
description: 0 -> 275 km/h in 5 s on +30 per mille, back to rest on -30 per mille
stop_time: 10.0
parameters:
  v0_kmh: 0.0
  speed_times_s: [0.0, 5.0, 10.0]
  speed_kmh: [0.0, 275.0, 0.0]
  grade_times_s: [0.0, 5.0, 5.0]
  grade_permille: [30.0, 30.0, -30.0]
segments:
  - {name: start-up, start: 0.0, end: 1.0, disturbance: 0.0}
  - {name: accelerate uphill, start: 1.0, end: 5.0, disturbance: 1.0}
  - {name: brake downhill, start: 5.0, end: 10.0, disturbance: 5.0}
