# The study's per-second table with its load halved. Verbatim (power_table.yaml) the table asks
# for more than this power unit's current limit allows (533 A peak per converter gives
# P_max = E_pk * 533 A for the pair: 1.25 MW at 23.5 kV, 1.08 MW at 20.2 kV) in six of its ten
# seconds; halved, every second is within the limit, so controllers can be compared on it.
blocksim_scenario: 1
name: power_table_half
description: per-second grid voltage table of the study, load table halved
stop_time: 11.0
parameters:
  grid_times_s: [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
  grid_kv: [27.5, 23.5, 21.7, 25.3, 27.9, 19.8, 22.1, 26.4, 24.0, 28.6, 20.2]
  use_power_table: 1
  p_aux_w: 0.0
  table_times_s: [0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 4.0, 4.0, 5.0, 5.0, 6.0, 6.0, 7.0, 7.0, 8.0, 8.0, 9.0, 9.0,
                  10.0, 10.0, 11.0]
  table_kw: [0, 0, 686, 686, 810, 810, -79.2, -79.2, 927, 927, -387, -387, 783, 783, -450, -450, 891, 891, -576, -576, 1062, 1062]
segments:
  - {name: start-up, start: 0.0, end: 1.0, disturbance: 0.0}
  - {name: "23.5 kV, 686 kW", start: 1.0, end: 2.0, disturbance: 1.0}
  - {name: "21.7 kV, 810 kW", start: 2.0, end: 3.0, disturbance: 2.0}
  - {name: "25.3 kV, -79.2 kW", start: 3.0, end: 4.0, disturbance: 3.0}
  - {name: "27.9 kV, 927 kW", start: 4.0, end: 5.0, disturbance: 4.0}
  - {name: "19.8 kV, -387 kW", start: 5.0, end: 6.0, disturbance: 5.0}
  - {name: "22.1 kV, 783 kW", start: 6.0, end: 7.0, disturbance: 6.0}
  - {name: "26.4 kV, -450 kW", start: 7.0, end: 8.0, disturbance: 7.0}
  - {name: "24.0 kV, 891 kW", start: 8.0, end: 9.0, disturbance: 8.0}
  - {name: "28.6 kV, -576 kW", start: 9.0, end: 10.0, disturbance: 9.0}
  - {name: "20.2 kV, 1062 kW", start: 10.0, end: 11.0, disturbance: 10.0}
