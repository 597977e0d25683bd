# Paper Section 5.2: 50 % loss of effectiveness of the outboard aileron from the start.
name: loe
description: "Section 5.2 - LOE l_1 = 0.5 on roa, Table 2 gust"
duration: 10.0
rate: 200
seed: 1
reference: {theta_r: 0.0, alpha_r: 0.0}
gust: {kind: one_minus_cosine, w0: 12.845, L: 47.9, t_start: 1.0}
faults:
  - {surface: roa, kind: loe, value: 0.5, start_time: 0.0}
