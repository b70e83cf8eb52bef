# The study's per-second table: catenary voltage and DC load power change every second
# (load per DC link, the train model bypassed). In six of the ten seconds it asks for more than
# this power unit can take at that voltage (see power_table_half.yaml): shown as it is.
blocksim_scenario: 1
name: power_table
description: per-second grid voltage and load table of the study
stop_time: 11.0
parameters:
  grid_times_s: [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
  grid_kv: [27.5, 23.5, 21.7, 25.3, 27.9, 19.8, 22.1, 26.4, 24.0, 28.6, 20.2]
  use_power_table: 1
  p_aux_w: 0.0
  table_times_s: [0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 4.0, 4.0, 5.0, 5.0, 6.0, 6.0, 7.0, 7.0, 8.0, 8.0, 9.0, 9.0,
                  10.0, 10.0, 11.0]
  table_kw: [0.0, 0.0, 1372, 1372, 1620, 1620, -158.4, -158.4, 1854, 1854, -774, -774, 1566, 1566, -900, -900,
             1782, 1782, -1152, -1152, 2124, 2124]
segments:
  - {name: start-up, start: 0.0, end: 1.0, disturbance: 0.0}
  - {name: "23.5 kV, 1372 kW", start: 1.0, end: 2.0, disturbance: 1.0}
  - {name: "21.7 kV, 1620 kW", start: 2.0, end: 3.0, disturbance: 2.0}
  - {name: "25.3 kV, -158.4 kW", start: 3.0, end: 4.0, disturbance: 3.0}
  - {name: "27.9 kV, 1854 kW", start: 4.0, end: 5.0, disturbance: 4.0}
  - {name: "19.8 kV, -774 kW", start: 5.0, end: 6.0, disturbance: 5.0}
  - {name: "22.1 kV, 1566 kW", start: 6.0, end: 7.0, disturbance: 6.0}
  - {name: "26.4 kV, -900 kW", start: 7.0, end: 8.0, disturbance: 7.0}
  - {name: "24.0 kV, 1782 kW", start: 8.0, end: 9.0, disturbance: 8.0}
  - {name: "28.6 kV, -1152 kW", start: 9.0, end: 10.0, disturbance: 9.0}
  - {name: "20.2 kV, 2124 kW", start: 10.0, end: 11.0, disturbance: 10.0}
