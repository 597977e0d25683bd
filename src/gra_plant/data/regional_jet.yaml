# Physics-based stand-in for the (unpublished) GRA aeroelastic model: a ~130-seat, twin
# under-wing-engine regional jet of the Embraer E190/E195 class at zero-fuel mass, symmetric
# (longitudinal) half-model.  Every number below carries its source or says "assumed".
#
# Axes: x aft from the nose tip, y to starboard, z up.  Angles in rad unless a key ends in _deg.
# Masses are for the WHOLE aircraft (both sides) and the half-model takes half of each; wing and
# tail stiffnesses are per side (one beam); the fuselage EI is the whole fuselage's, halved.

flight:
  speed: 241.4              # m/s, true airspeed V_a, Table 2 of the paper
  dynamic_pressure: 12826.0 # Pa, Table 2.  Implies rho = 2q/V^2 = 0.440 kg/m^3, whereas ISA at
                            # 8000 m gives 0.525 kg/m^3 (q would be 15300 Pa): the paper's V and q
                            # are used as printed and rho is derived from them.
  altitude: 8000.0          # m, Table 2 (documentation only: rho comes from q and V)
  mach: 0.78                # V / a, a = 308 m/s at ISA 8000 m (241.4 / 308 = 0.784)
  gravity: 9.80665          # m/s^2, standard gravity

fuselage:
  length: 36.24             # m, public E190 data (overall length 36.24 m)
  diameter: 3.01            # m, public E-jet data (fuselage width 3.01 m)
  ei: 4.0e9                 # N m^2, vertical bending stiffness, whole fuselage (assumed: 3 m
                            # Al-alloy shell, ~2 mm skin + stringers, E = 70 GPa; gives a
                            # 1st vertical bending near 6 Hz, typical of the class)
  structure_mass: 15900.0   # kg, fuselage structure + systems + furnishings, spread uniformly
                            # over the length (assumed; closes OEW ~ 27.9 t, public E190 data)
  payload_mass: 12100.0     # kg, passengers + cargo spread uniformly over the cabin (assumed;
                            # ~40 t zero-fuel mass, cf. public E190 MZFW 40.9 t)
  cabin_start: 4.0          # m, x where the cabin floor load starts (assumed)
  cabin_end: 29.0           # m, x where it ends (assumed)
  n_elements: 18            # FE beam elements along the fuselage (modelling choice)
  munk_factor: 0.85         # slender-body (k2 - k1) apparent-mass factor for fineness ~12
                            # (Munk/Multhopp; assumed)
  volume: 205.0             # m^3, displaced volume ~ 0.8 * pi/4 d^2 L (assumed)
  lumped:                   # point masses on the fuselage axis (assumed class values)
    nose_gear: {mass: 250.0, x: 3.5, pitch_inertia: 0.0}
    main_gear: {mass: 1300.0, x: 18.4, pitch_inertia: 0.0}
    vertical_tail: {mass: 450.0, x: 33.5, pitch_inertia: 900.0}

wing:
  span: 28.72               # m, public E190/E195 data (28.72 m)
  area: 92.5                # m^2, public E190/E195 data (92.5 m^2)
  taper: 0.28               # tip/root chord of the reference trapezoid (assumed; gives
                            # c_root 5.03 m, c_tip 1.41 m, MAC 3.56 m)
  sweep_quarter_chord_deg: 23.5   # deg, assumed for the E-jet class (~23-25 deg)
  x_apex: 13.7              # m, x of the reference-trapezoid root leading edge (assumed; puts
                            # the zero-fuel CG near 25 % MAC)
  root_station: 1.5         # m, side-of-body y where the root loads are taken (~ d/2)
  elastic_axis: 0.38        # chord fraction of the elastic axis (assumed: spars at 15/65 %)
  mass_axis: 0.43           # chord fraction of the section mass centre (assumed)
  front_spar: 0.15          # chord fraction of the front spar (Table 3's wing-tip sensor grid)
  gyration_radius: 0.24     # section radius of gyration about the mass axis / chord (assumed)
  ei_root: 2.0e8            # N m^2, bending stiffness at the root (assumed; sets the 1st
                            # symmetric wing bending near 3 Hz, typical of the class)
  gj_root: 2.0e8            # N m^2, torsion stiffness at the root (assumed; the engine-pitch/wing-torsion
                            # motion then couples with fuselage bending at 5.4 and 6.8 Hz)
  stiffness_exponent: 3.5   # EI, GJ ~ (c / c_root)^n  (box depth and width scale with chord)
  structure_mass: 4800.0    # kg, both wings incl. carry-through box and surfaces, no fuel
                            # (assumed ~ 12 % of MZFW)
  mass_exponent: 1.5        # wing mass per span ~ (c / c_root)^n (assumed)
  n_elements: 24            # FE elements outboard of the root station (modelling choice)
  n_strips: 28              # aerodynamic strips outboard of the root station
  engine:
    mass: 2350.0            # kg per engine: CF34-10E dry ~1.7 t + nacelle + pylon (assumed)
    y: 5.0                  # m, spanwise station, under-wing engines as on the E-jets (assumed)
    x_offset: -2.6          # m, engine CG relative to the elastic axis, forward (assumed)
    pitch_inertia: 2500.0   # kg m^2 about its own CG (assumed)
  airfoil:
    kappa: 0.95             # section lift slope / thin-aerofoil value (DATCOM Helmbold input)
    alpha_zero_lift_deg: -2.0   # deg, cambered supercritical section (assumed)
    cm0: -0.08              # section moment about the quarter chord (assumed)
  incidence_deg: 1.5        # deg, root incidence relative to the fuselage datum (assumed)
  twist_tip_deg: -3.0       # deg, linear wash-out at the tip (assumed)

horizontal_tail:
  span: 10.0                # m (assumed for the class)
  area: 23.0                # m^2 (assumed: tail volume ~ 1.1)
  taper: 0.40               # (assumed)
  sweep_quarter_chord_deg: 28.0   # deg (assumed)
  x_apex: 30.6              # m, x of the root leading edge (assumed)
  elastic_axis: 0.40        # chord fraction (assumed)
  mass_axis: 0.45           # chord fraction (assumed)
  gyration_radius: 0.24     # (assumed)
  ei_root: 1.5e7            # N m^2 (assumed; tail bending well above the wing modes)
  gj_root: 1.2e7            # N m^2 (assumed)
  stiffness_exponent: 3.0
  structure_mass: 600.0     # kg, both sides incl. elevators (assumed)
  mass_exponent: 1.0
  n_elements: 6
  n_strips: 8
  efficiency: 0.90          # dynamic-pressure ratio q_t / q (assumed)
  downwash_gradient: 0.40   # d(eps)/d(alpha) at the tail (assumed; 2 CL_a/(pi A) = 0.46 for an
                            # elliptic wing, reduced for the tail's height and distance)
  incidence_deg: 0.0        # deg, tail setting (assumed; 1-g trim then needs -0.5 deg elevator)
  kappa: 0.95

controls:                   # positive deflection: trailing edge down (right = left, symmetric)
  roa: {eta_start: 0.75, eta_end: 0.95, chord_ratio: 0.25}   # outboard aileron, semi-span
                                                              # fractions (assumed)
  ria: {eta_start: 0.55, eta_end: 0.73, chord_ratio: 0.25}   # inboard aileron (assumed)
  re: {eta_start: 0.08, eta_end: 0.95, chord_ratio: 0.30}    # elevator, tail semi-span
  flap_efficiency: 0.80     # empirical viscous/transonic loss on thin-aerofoil flap
                            # effectiveness (DATCOM-style correction factor, assumed)

aero:
  lift_to_drag: 16.0        # cruise L/D for the speed (surge) equation (assumed for the class)
  rfa_lag: 8.0              # the paper's "only one lag term (the value is 8)"
  rfa_lag_kind: dimensional # 'dimensional': 8 rad/s -> reduced b = 8 * (MAC/2) / V = 0.059,
                            # near Jones' slow root 0.0455 and the best of the readings
                            # compared (see rfa.py); 'reduced': b = 8 in k units
  gust_lag_reduced: 0.27    # reduced lag root of the gust columns only.  The paper's Bg was
                            # supplied separately by Alenia; one slow root (0.059) fits the
                            # Sears function with ~34 % error (gust lift 35 % low at the gust
                            # frequency), the best single root 0.25-0.3 with ~11 % (rfa.py)
  k_max: 1.5                # highest reduced frequency fitted (about 32 Hz at V)
  n_k: 28                   # reduced frequencies in the fit (log-spaced, plus k = 0)
  gust_wing_groups: 6       # spanwise wing strip groups, each with its own gust delay tap
  pade_max_delay: 0.02      # s, longest delay per 2nd-order Pade section of the gust chain

sensors:
  imu_x: 16.0               # m, IMU station "near the centre of gravity" (Table 3)
  filter_bandwidth_hz: 60.0 # Hz, 1st-order anti-alias/strain-gauge filter on accelerations and
                            # loads (assumed), so Eq. 1 needs no D u term

structure:
  n_modes: 22               # elastic modes retained, the paper's "22 modes" (Section 5)
  damping_ratio: 0.02       # modal structural damping (assumed, typical 1-3 %)
