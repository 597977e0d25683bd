# 1,000 runs of 10 s through the loop: 500 random cases, each flown by FTC and SOF. A case
# draws a CS-25 gust gradient, one fault (none, LOE, LIP or OFC) and its size and onset, a
# stiffness and a mass perturbation of the plant (the E·d uncertainty of the paper) and its own
# sensor-noise seed, all from numpy.random.default_rng([seed, case]).
name: monte-carlo
description: "500 random cases x FTC/SOF: gusts, faults, onsets, plant perturbations, noise"
base: normal
duration: 10 s
controllers: [ftc, sof]
through: loop
keep: none
sampling: random
samples: 500
seed: 2026
gust: {kind: cs25, altitude: 8000 m, t_start: 1 s,
       mtow: 51800, mlw: 44000, mzfw: 40900, zmo: 12497 m}
axes:
  gust.H: {uniform: [9 m, 107 m]}
  fault:
    - none
    - {kind: loe, surface: [roa, ria], value: {uniform: [0.2, 0.8]}}
    - {kind: lip, surface: [roa, ria], value: {uniform: [-5deg, 5deg]}}
    - {kind: ofc_solid, surface: roa, amplitude: {uniform: [0.5deg, 2deg]}, frequency: [3 Hz, 7 Hz]}
  fault.onset: {uniform: [0.5 s, 5 s]}
  perturb.stiffness: {uniform: [-0.1, 0.1]}
  perturb.mass: {uniform: [-0.05, 0.05]}
  noise.seed: per_case
limits: {rbm: 800 kN*m, rtm: 100 kN*m, nz: 1.0}
worst: 10
