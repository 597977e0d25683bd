# Not in the paper: the fault happens in flight. The outboard aileron locks at 5 deg at
# t = 3 s (injected through /gra/faults/inject like any fault) and the Table 2 gust arrives at
# t = 4 s, so the estimator must detect the lock and the controller re-allocate within a second.
name: midflight
description: "roa locks at 5 deg at t = 3 s, Table 2 gust at t = 4 s"
duration: 10.0
rate: 200
seed: 1
reference: {theta_r: 0.0, alpha_r: 0.0}
gust: {kind: one_minus_cosine, w0: 12.845, L: 47.9, t_start: 4.0}
faults:
  - {surface: roa, kind: lip, value: 5deg, start_time: 3.0}
