# Mass-spring-damper m x'' + c x' + k x = F sin(w t). Reference: scipy solve_ivp, rtol 1e-10.
blocksim: 1
name: msd
solver: {method: ode4, dt: 1.0e-4, stop_time: 2.0}
parameters: {m_kg: 2.0, c_nsm: 0.8, k_nm: 50.0, f_n: 3.0, w_rad_s: 7.0}
blocks:
  plant: {type: continuous.StateSpace,
          params: {A: [[0, 1], ["-k_nm / m_kg", "-c_nsm / m_kg"]], B: [[0], ["1 / m_kg"]],
                   C: [[1, 0], [0, 1]], D: [[0], [0]], x0: [0.1, 0.0]}}
  force: {type: sources.Sine, params: {amplitude: f_n, frequency_hz: "w_rad_s / (2 * pi)"}}
connections:
  - force.y -> plant.u
log: {signals: [plant.y], decimation: 20}
