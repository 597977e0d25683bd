# The CS-25.341(a) tuned-gust load envelope: what `gra-sil sweep --H 9:107:10` runs, as a
# campaign. The Table 2 flight condition (base scenario `normal`, 6 s) meets the CS-25
# '1-cosine' gust of each gradient H at 8000 m, F_g from public E190-class masses (0.93 there),
# starting at t = 1 s; each of FTC, SOF and OL flies every gust through the monolithic loop.
name: cs25-envelope
description: "CS-25 tuned-gust sweep, H = 9-107 m at 8000 m, FTC / SOF / OL"
base: normal
duration: 6 s
controllers: [ftc, sof, ol]
through: loop
keep: none
sampling: grid
gust: {kind: cs25, altitude: 8000 m, t_start: 1 s,
       mtow: 51800, mlw: 44000, mzfw: 40900, zmo: 12497 m}
axes:
  gust.H: {start: 9 m, stop: 107 m, step: 10 m}
limits: {rbm: 800 kN*m, rtm: 60 kN*m}
worst: 5
