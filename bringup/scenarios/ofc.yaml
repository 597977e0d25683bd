# Paper Section 5.4: a 'solid' oscillatory failure of the outboard aileron, 2 deg at 7 Hz.
name: ofc
description: "Section 5.4 - solid OFC 2 deg, 7 Hz on roa, Table 2 gust"
duration: 10.0
rate: 200
seed: 1
reference: {theta_r: 0.0, alpha_r: 0.0}
gust: {kind: one_minus_cosine, w0: 12.845, L: 47.9, t_start: 1.0}
faults:
  - {surface: roa, kind: ofc_solid, amplitude: 2deg, frequency: 7.0, start_time: 0.0}
