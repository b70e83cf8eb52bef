# Model mismatch: the plant's L_n and C_d 10 % below the values the controller was designed for
# (the controller keeps L_n = 5.4 mH in its decoupling), on the grade-change profile.
blocksim_scenario: 1
name: mismatch_minus
description: L_n and C_d x 0.9, flat -> uphill -> downhill
stop_time: 10.0
parameters:
  ln_h: 5.4e-3 * 0.9
  cd_f: 6.0e-3 * 0.9
  grade_times_s: [0.0, 3.0, 3.0, 6.5, 6.5]
  grade_permille: [0.0, 0.0, 20.0, 20.0, -20.0]
segments:
  - {name: start-up, start: 0.0, end: 1.0, disturbance: 0.0}
  - {name: flat, start: 1.0, end: 3.0, disturbance: 1.0}
  - {name: uphill, start: 3.0, end: 6.5, disturbance: 3.0}
  - {name: downhill, start: 6.5, end: 10.0, disturbance: 6.5}
