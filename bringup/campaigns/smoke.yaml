# A quick campaign: 10 cases x FTC/SOF = 20 runs of 10 s through the monolithic loop, mixing
# faults (none, LOE, LIP, OFC on roa) with CS-25 gust gradients, at 8000 m with F_g from
# E190-class masses (as `gra-sil sweep`).
name: smoke
description: "20 loop runs of 10 s: mixed faults and CS-25 gust lengths, FTC and SOF"
base: normal
duration: 10 s
controllers: [ftc, sof]
through: loop
keep: none
sampling: grid
seed: 1
gust: {kind: cs25, altitude: 8000 m, t_start: 1 s,
       mtow: 51800, mlw: 44000, mzfw: 40900, zmo: 12497 m}
axes:
  fault:
    - none
    - {kind: loe, surface: roa, value: 0.5, start_time: 1 s}
    - {kind: lip, surface: roa, value: 5deg, start_time: 1 s}
    - {kind: lip, surface: ria, value: -3deg, start_time: 3 s}
    - {kind: ofc_solid, surface: roa, amplitude: 2deg, frequency: 7 Hz, start_time: 1 s}
  gust.H: [29 m, 89 m]
limits: {rbm: 800 kN*m, rtm: 100 kN*m, nz: 1.0}
worst: 5
