# Paper Section 5.3: the outboard aileron locked at 5 deg during the whole simulation.
name: lip
description: "Section 5.3 - roa locked in place at 5 deg, Table 2 gust"
duration: 10.0
rate: 200
seed: 1
reference: {theta_r: 0.0, alpha_r: 0.0}
gust: {kind: one_minus_cosine, w0: 12.845, L: 47.9, t_start: 1.0}
faults:
  - {surface: roa, kind: lip, value: 5deg, start_time: 0.0}
