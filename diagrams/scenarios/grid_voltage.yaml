# Grid voltage steps: 27.5 kV -> 19 kV at 3 s -> 27.5 kV at 6 s -> 29 kV at 8 s (flat, 200 km/h).
blocksim_scenario: 1
name: grid_voltage
description: catenary 27.5 -> 19 -> 27.5 -> 29 kV
stop_time: 10.0
parameters:
  grid_times_s: [0.0, 3.0, 6.0, 8.0]
  grid_kv: [27.5, 19.0, 27.5, 29.0]
segments:
  - {name: start-up, start: 0.0, end: 1.0, disturbance: 0.0}
  - {name: 27.5 kV, start: 1.0, end: 3.0, disturbance: 1.0}
  - {name: 19 kV, start: 3.0, end: 6.0, disturbance: 3.0}
  - {name: 27.5 kV again, start: 6.0, end: 8.0, disturbance: 6.0}
  - {name: 29 kV, start: 8.0, end: 10.0, disturbance: 8.0}
