# The DC-3 (models/dc3.yaml) open loop through the node graph: the Loads Kernel tutorial's
# CS-25 gust (H = 23 m, 70 m/s, sea level, F_g from the job's masses), starting at t = 0.5 s.
# gra-sil run models/scenarios/dc3_gust.yaml --controller ol
name: dc3_gust
description: "DC-3, CS-25 gust H = 23 m at 70 m/s, sea level (open loop)"
duration: 3.0
rate: 200
seed: 1
reference: {theta_r: 0.0, alpha_r: 0.0}
gust: {kind: cs25, H: 23.0, altitude: 0.0, t_start: 0.5, mlw: 11793.40, mtow: 11883.98,
       mzfw: 10594.47, zmo: 8046.72, rho: 1.225}
faults: []
plant: {config: ../dc3.yaml}
