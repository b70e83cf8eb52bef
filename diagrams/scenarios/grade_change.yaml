# Flat -> uphill -> downhill at +-20 per mille, 200 km/h, 27.5 kV (the load goes from cruise
# to the traction limit and then to regenerative braking).
blocksim_scenario: 1
name: grade_change
description: flat -> +20 per mille -> -20 per mille at 200 km/h
stop_time: 10.0
parameters:
  grade_times_s: [0.0, 3.0, 3.0, 6.5, 6.5]
  grade_permille: [0.0, 0.0, 20.0, 20.0, -20.0]
segments:
  - {name: start-up, start: 0.0, end: 1.0, disturbance: 0.0}
  - {name: flat, start: 1.0, end: 3.0, disturbance: 1.0}
  - {name: uphill, start: 3.0, end: 6.5, disturbance: 3.0}
  - {name: downhill, start: 6.5, end: 10.0, disturbance: 6.5}
