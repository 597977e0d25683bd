# Paper Section 5.1: healthy surfaces, r = [0, 0], the Table 2 '1-cosine' gust (Eq. 2).
name: normal
description: "Section 5.1 - no actuator fault, Table 2 gust"
duration: 10.0
rate: 200
seed: 1
reference: {theta_r: 0.0, alpha_r: 0.0}
gust: {kind: one_minus_cosine, w0: 12.845, L: 47.9, t_start: 1.0}
faults: []
