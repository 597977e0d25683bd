# Model description of the DLR DC-3 aeroelastic model (models/dc3/, BSD 3-Clause, see its
# README, LICENSE and AUTHORS.md), for gra_plant.fe_builder: Nastran matrices + DLM aero.
# Values follow the Loads Kernel job models/dc3/JCLs/jcl_dc3_gust_H23.py unless noted.
# Paths are relative to this file. Units SI; angles may carry units (5deg).
name: DC-3 (DLR Loads Kernel tutorial model, mass case M3)
builder: nastran_dlm

structure:
  matrices: dc3/fem/SOL103_M3.mtx.h5      # KGG, MGG, GM (MSC Nastran HDF5 matrix output)
  mass_case: M3                           # label only: the mass is the one in MGG
  dof_table: rbe2                         # USET from the RBE2 cards (their size is checked against GM)
  bulk: [dc3/fem/structure_only.bdf]      # GRID, RBE2, CORD2R (and their includes)
  elastic_modes: [7, 26]                  # free-free modes kept (1-based, inclusive): 20 elastic
  damping: 0.02                           # modal damping ratio of every elastic mode
  rigid_body: [heave, pitch]              # symmetric flight: heave and pitch about the CG

flight:
  speed: 70.0              # TAS, m/s
  altitude: 0.0            # m, ISA (density from it)
  mach: 0.27               # of the aero matrices (jcl 'Ma'); tas2Ma(70, 0) = 0.206 is the flight Mach
  gravity: 9.80665
  load_factor: 1.0

reference:
  c_ref: 3.508             # reduced frequency k = omega c_ref / (2 V), Nastran definition
  b_ref: 29.0
  S_ref: 91.7
  x_ref: [8.566, 0.0, 0.0] # moment reference (MAC) of the job

aero:
  caero: [dc3/aero/vt/vt.CAERO1, dc3/aero/left-ht/left-ht.CAERO1, dc3/aero/right-ht/right-ht.CAERO1,
          dc3/aero/left-wing/left-wing.CAERO1, dc3/aero/right-wing/right-wing.CAERO1]
  aesurf: [dc3/aero/vt/vt.AESURF, dc3/aero/left-ht/left-ht.AESURF, dc3/aero/right-ht/right-ht.AESURF,
           dc3/aero/left-wing/left-wing.AESURF, dc3/aero/right-wing/right-wing.AESURF]
  aelist: [dc3/aero/vt/vt.AELIST, dc3/aero/left-ht/left-ht.AELIST, dc3/aero/right-ht/right-ht.AELIST,
           dc3/aero/left-wing/left-wing.AELIST, dc3/aero/right-wing/right-wing.AELIST]
  camber_twist: dc3/fem/w2gj_list.DMI_merge   # DMI W2GJ, per box (all zero in this model)
  reduced_frequencies: [0.001, 0.1, 0.3, 0.6, 1.0, 1.5, 2.0, 3.0]   # plus k = 0 (VLM)
  n_lags: 4
  lag_roots: [0.1, 0.3, 0.8, 2.0]           # reduced Roger poles (the job gives only their number)
  spline: nearest_neighbour                 # each box to its nearest GRID, rigidly
  gust_tap_spacing: 0.5                     # m: boxes interpolate linearly between taps this far apart
  pade_max_delay: 0.01                      # s per 2nd-order Pade section of the gust delay chain
  input_filter_hz: 100.0                    # surfaces and gust act through this first-order filter

monitoring:
  stations: dc3/fem/export_monitoring-stations.csv   # MONPNT1 + AECOMP + SET1 (+ CORD2R axes)
  root: WR01                                # its Mx and My are the graph's RBM and RTM

# The graph's three surfaces (Table 1: roa, ria, re). The DC-3 has one aileron per side: the
# outer and inner halves of both ailerons (spanwise box strips) stand in for roa and ria, moved
# symmetrically as on the paper's half-model; re is both elevators. Positive = trailing edge down.
controls:
  roa: {aesurf: [AIL-RIG, AIL-LFT], span_fraction: [0.5, 1.0]}
  ria: {aesurf: [AIL-RIG, AIL-LFT], span_fraction: [0.0, 0.5]}
  re: {aesurf: [ELE-RIG, ELE-LFT], span_fraction: [0.0, 1.0]}
trim_surface: re

# Table 3's ten sensors: grid, component (1-6 = x, y, z, rx, ry, rz in basic axes) and kind.
# The fuselage is one RBE2 on grid 100004; 100005 is the fuselage grid nearest the CG.
sensors:
  z: {grid: 100005, component: 3, kind: displacement}
  theta: {grid: 100005, component: 5, kind: displacement}
  q: {grid: 100005, component: 5, kind: velocity}
  alpha: {grid: 100005, component: 5, kind: alpha}
  a_z: {grid: 100005, component: 3, kind: acceleration}
  n_z: {grid: 100005, component: 3, kind: load_factor}
  z_wing: {grid: 64090031, component: 3, kind: displacement}
  theta_wing: {grid: 64090031, component: 5, kind: displacement}
  a_z_wing: {grid: 64090031, component: 3, kind: acceleration}
  alpha_nose: {grid: 100001, component: 5, kind: alpha_vane}

gust:                      # CS-25 341(a) parameters of the job (gust_para)
  zmo: 8046.72
  mlw: 11793.40
  mtow: 11883.98
  mzfw: 10594.47
  dive_mach: 0.334
