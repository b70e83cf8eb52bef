# The one-episode all-situation sequence (10 s): 1 s start on flat track, then the gradient
# changes every 1.5 s so that each 3 s window around a change covers one of
# uphill->downhill, downhill->flat, flat->downhill, downhill->uphill, uphill->flat
# (200 km/h, +-20 per mille), and one neutral section (0.4 s dead) placed by the seed.
blocksim_scenario: 1
name: all_situation
description: one episode of every situation, neutral section placed by the seed
stop_time: 10.0
random:
  ns_start_s: {uniform: [2.0, 8.5]}
parameters:
  grade_times_s: [0.0, 1.0, 1.0, 2.5, 2.5, 4.0, 4.0, 5.5, 5.5, 7.0, 7.0, 8.5, 8.5]
  grade_permille: [0.0, 0.0, 20.0, 20.0, -20.0, -20.0, 0.0, 0.0, -20.0, -20.0, 20.0, 20.0, 0.0]
  dead_start_s: [ns_start_s]
  dead_end_s: [ns_start_s + 0.4]
segments:
  - {name: start (flat), start: 0.0, end: 1.0, disturbance: 0.0}
  - {name: uphill, start: 1.0, end: 2.5, disturbance: 1.0}
  - {name: uphill->downhill, start: 2.5, end: 4.0, disturbance: 2.5}
  - {name: downhill->flat, start: 4.0, end: 5.5, disturbance: 4.0}
  - {name: flat->downhill, start: 5.5, end: 7.0, disturbance: 5.5}
  - {name: downhill->uphill, start: 7.0, end: 8.5, disturbance: 7.0}
  - {name: uphill->flat, start: 8.5, end: 10.0, disturbance: 8.5}
