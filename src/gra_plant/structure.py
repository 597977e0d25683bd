"""Finite-element beam model of the symmetric half-aircraft and its normal modes.

Every beam (fuselage, wing, horizontal tail) is built from two-node elements with Euler-Bernoulli
bending (cubic Hermite deflection) and St-Venant torsion (linear twist).  Each node carries three
global degrees of freedom ``(w, r_x, r_y)``: the vertical displacement (z up) and the small
rotations about the aircraft x (aft) and y (starboard) axes, so a swept element couples bending
and streamwise pitch exactly.  For an element along the in-plane unit vector ``e = (e_x, e_y)``
the local bending slope and twist are ``b = e_y r_x - e_x r_y`` and ``theta = e_x r_x + e_y r_y``
(``r_y`` is nose-up pitch; twist is leading-edge up).

The element energies are the textbook ones::

    U = 1/2 int EI (w'')^2 + GJ (theta')^2 ds
    T = 1/2 int m (w_dot - d theta_dot)^2 + I_cg theta_dot^2 ds

(``d``: mass axis aft of the elastic axis), integrated by 4-point Gauss quadrature so that the
mass matrix is the exact consistent one.  The mass is kept as a set of *mass points* (Gauss
points and lumped masses with their vertical-displacement rows), which gives the mass matrix
``M = R^T diag(m) R + R_r^T diag(I) R_r`` and, with the same data, the inertial loads for
force-summation load recovery.

Symmetric half-model: nodes on the plane of symmetry (the fuselage and the wing and tail roots)
have ``r_x = 0`` (the symmetric boundary condition); the fuselage has half its mass and
stiffness.  Rigid-body modes (plunge ``z_a`` of the CG and pitch ``theta`` about the CG) are
constructed exactly; the elastic modes are the non-zero eigenpairs of ``K phi = w^2 M phi``
(``scipy.linalg.eigh``), mass-normalised and hence mass-orthogonal to both rigid modes (mean
axes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import eigh

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
_GAUSS_X = 0.5 * (_GAUSS_X + 1.0)
_GAUSS_W = 0.5 * _GAUSS_W


class StructureError(ValueError):
    """A structural model cannot be built from the given data; the message says why."""


# --------------------------------------------------------------------------- planform geometry
@dataclass(frozen=True)
class Planform:
    """Trapezoidal reference planform of one side of a lifting surface.

    ``chord(y) = c_r (1 - (1 - taper) y / s)``; the leading edge is swept so that the quarter
    chord has sweep ``sweep_qc``.  ``x_apex`` is the root leading edge at ``y = 0``.
    """

    semispan: float
    area: float
    taper: float
    sweep_qc: float
    x_apex: float

    @property
    def c_root(self) -> float:
        return self.area / (self.semispan * (1.0 + self.taper))

    @property
    def aspect_ratio(self) -> float:
        return (2.0 * self.semispan) ** 2 / self.area

    @property
    def mac(self) -> float:
        t = self.taper
        return 2.0 / 3.0 * self.c_root * (1 + t + t * t) / (1 + t)

    @property
    def y_mac(self) -> float:
        t = self.taper
        return self.semispan / 3.0 * (1 + 2 * t) / (1 + t)

    def tan_sweep(self, fraction: float) -> float:
        """Tangent of the sweep of the constant-chord-fraction line ``fraction``."""
        tan_le = math.tan(self.sweep_qc) + 4 * 0.25 * (1 - self.taper) / (
            self.aspect_ratio * (1 + self.taper))
        return tan_le - 4 * fraction * (1 - self.taper) / (self.aspect_ratio * (1 + self.taper))

    def chord(self, y: Any) -> Any:
        return self.c_root * (1.0 - (1.0 - self.taper) * np.asarray(y) / self.semispan)

    def x_le(self, y: Any) -> Any:
        return self.x_apex + np.asarray(y) * self.tan_sweep(0.0)

    def x_at(self, y: Any, fraction: float) -> Any:
        """x of the chord-fraction point ``fraction`` at span station ``y``."""
        return self.x_le(y) + fraction * self.chord(y)


def planform_from(section: dict[str, Any]) -> Planform:
    """Planform of a ``wing`` / ``horizontal_tail`` config section."""
    return Planform(
        semispan=0.5 * section["span"], area=section["area"], taper=section["taper"],
        sweep_qc=math.radians(section["sweep_quarter_chord_deg"]), x_apex=section["x_apex"],
    )


# --------------------------------------------------------------------------- generic FE assembly
@dataclass
class _Element:
    n1: int
    n2: int
    ei: float
    gj: float
    m: float       # mass per unit length
    d: float       # mass-axis offset aft of the elastic axis, normal to the beam
    icg: float     # rotary inertia per unit length about the mass axis
    group: str     # 'fuselage' | 'wing' | 'htail' | 'beam'


@dataclass
class BeamModel:
    """Assembled FE model: stiffness, mass, mass points and point interpolation.

    Attributes
    ----------
    K, M : ndarray
        Reduced (free-DOF) stiffness and mass matrices.
    dof : ndarray
        ``dof[node, j]`` is the free-DOF index of node component ``j`` (0 w, 1 r_x, 2 r_y), or
        -1 where constrained.
    """

    nodes: np.ndarray
    elements: list[_Element]
    dof: np.ndarray
    K: np.ndarray
    M: np.ndarray
    K_groups: dict[str, np.ndarray]
    mass_m: np.ndarray        # (P,) point masses
    mass_xy: np.ndarray       # (P, 2) their positions
    mass_rows: np.ndarray        # (P, n) vertical displacement rows
    mass_group: list[str]
    rot_inertia: np.ndarray         # (Q,) rotary inertias
    rot_axis: np.ndarray      # (Q, 2) in-plane unit axis
    rot_rows: np.ndarray         # (Q, n) rotation rows about that axis
    rot_xy: np.ndarray        # (Q, 2) positions
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_dof(self) -> int:
        return self.K.shape[0]

    def element_direction(self, e: _Element) -> tuple[float, float, float]:
        p1, p2 = self.nodes[e.n1], self.nodes[e.n2]
        L = float(np.hypot(*(p2 - p1)))
        return (p2[0] - p1[0]) / L, (p2[1] - p1[1]) / L, L

    def point_rows(self, ie: int, xi: float) -> np.ndarray:
        """Rows (3, n) giving ``(w, r_x, r_y)`` on element ``ie`` at local ``xi`` in [0, 1]."""
        e = self.elements[ie]
        ex, ey, L = self.element_direction(e)
        T = np.array([[1.0, 0, 0], [0, ey, -ex], [0, ex, ey]])
        S = _local_shape(xi, L)                    # (3, 6) local (w, b, theta) from local dofs
        G = np.zeros((6, self.n_dof))
        for k, node in enumerate((e.n1, e.n2)):
            for j in range(3):
                col = self.dof[node, j]
                if col >= 0:
                    G[3 * k: 3 * k + 3, col] += T[:, j]
        return T.T @ S @ G

    def locate(self, group: str, coord: float, axis: int) -> tuple[int, float]:
        """Element of ``group`` spanning ``coord`` along global ``axis`` (0 x, 1 y), and xi."""
        for ie, e in enumerate(self.elements):
            if e.group != group:
                continue
            a, b = self.nodes[e.n1, axis], self.nodes[e.n2, axis]
            lo, hi = min(a, b), max(a, b)
            if lo - 1e-9 <= coord <= hi + 1e-9 and hi > lo:
                return ie, float(np.clip((coord - a) / (b - a), 0.0, 1.0))
        raise StructureError(f"no {group} element contains coordinate {coord:.4g} on axis {axis}")

    def rows_at(self, group: str, coord: float, axis: int) -> np.ndarray:
        ie, xi = self.locate(group, coord, axis)
        return self.point_rows(ie, xi)

    def beam_x(self, group: str, y: float) -> float:
        """x of the elastic axis of ``group`` at span station ``y``."""
        ie, xi = self.locate(group, y, 1)
        e = self.elements[ie]
        return float((1 - xi) * self.nodes[e.n1, 0] + xi * self.nodes[e.n2, 0])


def _local_shape(xi: float, L: float) -> np.ndarray:
    """Local (w, dw/ds, theta) at ``xi`` from element dofs (w1, b1, th1, w2, b2, th2)."""
    N = [1 - 3 * xi**2 + 2 * xi**3, L * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3,
         L * (-(xi**2) + xi**3)]
    dN = [(-6 * xi + 6 * xi**2) / L, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / L,
          -2 * xi + 3 * xi**2]
    S = np.zeros((3, 6))
    S[0, [0, 1, 3, 4]] = N
    S[1, [0, 1, 3, 4]] = dN
    S[2, [2, 5]] = [1 - xi, xi]
    return S


def _element_stiffness(L: float, ei: float, gj: float) -> np.ndarray:
    """Exact uniform Euler-Bernoulli + St-Venant element stiffness in local dofs."""
    k = np.zeros((6, 6))
    kb = ei / L**3 * np.array([[12, 6 * L, -12, 6 * L], [6 * L, 4 * L * L, -6 * L, 2 * L * L],
                               [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L * L, -6 * L, 4 * L * L]])
    idx = [0, 1, 3, 4]
    k[np.ix_(idx, idx)] = kb
    k[np.ix_([2, 5], [2, 5])] = gj / L * np.array([[1.0, -1.0], [-1.0, 1.0]])
    return k


def assemble(
    nodes: np.ndarray,
    elements: list[_Element],
    constrained: list[tuple[int, int]],
    lumped: list[dict[str, Any]],
    info: dict[str, Any] | None = None,
) -> BeamModel:
    """Assemble K and the mass points of a beam structure.

    Parameters
    ----------
    nodes : ndarray (N, 2)
        Node positions (x, y).
    elements : list of _Element
    constrained : list of (node, component)
        Removed DOFs (component 0 w, 1 r_x, 2 r_y).
    lumped : list of dict
        Point masses: ``node``, ``mass``, ``x``, ``y`` (position, rigidly offset from the node),
        ``pitch_inertia`` (about y), ``group``.
    """
    n_nodes = nodes.shape[0]
    dof = -np.ones((n_nodes, 3), dtype=int)
    fixed = set(constrained)
    count = 0
    for i in range(n_nodes):
        for j in range(3):
            if (i, j) not in fixed:
                dof[i, j] = count
                count += 1
    model = BeamModel(
        nodes=nodes, elements=elements, dof=dof, K=np.zeros((count, count)),
        M=np.zeros((count, count)), K_groups={}, mass_m=np.zeros(0), mass_xy=np.zeros((0, 2)),
        mass_rows=np.zeros((0, count)), mass_group=[], rot_inertia=np.zeros(0),
        rot_axis=np.zeros((0, 2)), rot_rows=np.zeros((0, count)), rot_xy=np.zeros((0, 2)),
        info=dict(info or {}),
    )
    m_list, xy_list, R_list, g_list = [], [], [], []
    I_list, ax_list, Rr_list, rxy_list = [], [], [], []
    for ie, e in enumerate(elements):
        ex, ey, L = model.element_direction(e)
        if L <= 0.0:
            raise StructureError(f"element {ie} ({e.group}) has zero length")
        T = np.array([[1.0, 0, 0], [0, ey, -ex], [0, ex, ey]])
        G = np.zeros((6, count))
        for k, node in enumerate((e.n1, e.n2)):
            for j in range(3):
                if dof[node, j] >= 0:
                    G[3 * k: 3 * k + 3, dof[node, j]] += T[:, j]
        ke = G.T @ _element_stiffness(L, e.ei, e.gj) @ G
        model.K += ke
        model.K_groups.setdefault(e.group + "_bending", np.zeros((count, count)))
        model.K_groups.setdefault(e.group + "_torsion", np.zeros((count, count)))
        model.K_groups[e.group + "_bending"] += G.T @ _element_stiffness(L, e.ei, 0.0) @ G
        model.K_groups[e.group + "_torsion"] += G.T @ _element_stiffness(L, 0.0, e.gj) @ G
        p1 = nodes[e.n1]
        normal = np.array([ey, -ex])            # in-plane normal, aft for a starboard wing
        for xi, wg in zip(_GAUSS_X, _GAUSS_W, strict=True):
            S = _local_shape(xi, L) @ G
            pos = p1 + xi * (nodes[e.n2] - p1)
            m_list.append(e.m * L * wg)
            xy_list.append(pos + e.d * normal)
            R_list.append(S[0] - e.d * S[2])
            g_list.append(e.group)
            if e.icg > 0.0:
                I_list.append(e.icg * L * wg)
                ax_list.append([ex, ey])
                Rr_list.append(S[2])
                rxy_list.append(pos)
    for item in lumped:
        node = item["node"]
        dx = item["x"] - nodes[node, 0]
        dy = item["y"] - nodes[node, 1]
        row = np.zeros(count)
        for j, coef in ((0, 1.0), (1, dy), (2, -dx)):   # w + r_x dy - r_y dx (rigid offset)
            if dof[node, j] >= 0:
                row[dof[node, j]] += coef
        m_list.append(item["mass"])
        xy_list.append([item["x"], item["y"]])
        R_list.append(row)
        g_list.append(item["group"])
        if item.get("pitch_inertia", 0.0) > 0.0 and dof[node, 2] >= 0:
            rrow = np.zeros(count)
            rrow[dof[node, 2]] = 1.0
            I_list.append(item["pitch_inertia"])
            ax_list.append([0.0, 1.0])
            Rr_list.append(rrow)
            rxy_list.append([item["x"], item["y"]])
    model.mass_m = np.array(m_list)
    model.mass_xy = np.array(xy_list).reshape(-1, 2)
    model.mass_rows = np.array(R_list).reshape(-1, count)
    model.mass_group = g_list
    model.rot_inertia = np.array(I_list)
    model.rot_axis = np.array(ax_list).reshape(-1, 2)
    model.rot_rows = np.array(Rr_list).reshape(-1, count)
    model.rot_xy = np.array(rxy_list).reshape(-1, 2)
    model.M = (model.mass_rows.T * model.mass_m) @ model.mass_rows
    if model.rot_inertia.size:
        model.M += (model.rot_rows.T * model.rot_inertia) @ model.rot_rows
    model.M = 0.5 * (model.M + model.M.T)
    return model


# --------------------------------------------------------------------------- aircraft half-model
def _mesh_counts(cfg: dict[str, Any]) -> tuple[int, int, int]:
    return (cfg["fuselage"]["n_elements"], cfg["wing"]["n_elements"],
            cfg["horizontal_tail"]["n_elements"])


_N_CARRY_THROUGH = 2


def available_elastic_modes(cfg: dict[str, Any]) -> int:
    """Number of elastic modes the half-model mesh of ``cfg`` has (free DOFs minus 2 rigid)."""
    nf, nw, nh = _mesh_counts(cfg)
    fus_nodes = nf + 1
    other_nodes = _N_CARRY_THROUGH + nw + nh
    return 2 * fus_nodes + 3 * other_nodes - 2


def _snap(grid: np.ndarray, value: float, taken: set[int]) -> int:
    order = np.argsort(np.abs(grid - value))
    for i in order:
        if int(i) not in taken and 0 < i < len(grid) - 1:
            grid[i] = value
            taken.add(int(i))
            return int(i)
    raise StructureError(f"cannot place a fuselage node at x = {value:.3f} m")


def build_half_model(
    cfg: dict[str, Any], stiffness_scale: float = 1.0, mass_scale: float = 1.0
) -> BeamModel:
    """FE model of the symmetric half-aircraft described by a validated config.

    Fuselage: beam on the x axis (half mass and stiffness).  Wing: unswept carry-through box
    from the centreline to the root station, then a beam along the swept elastic axis to the
    tip, with the under-wing engine as a lumped mass offset forward of the elastic axis.
    Horizontal tail: swept beam from the fuselage.  ``stiffness_scale`` and ``mass_scale``
    multiply every stiffness and mass (model-uncertainty runs).
    """
    fus, wing, ht = cfg["fuselage"], cfg["wing"], cfg["horizontal_tail"]
    pw, ph = planform_from(wing), planform_from(ht)
    nf, nw, nh = _mesh_counts(cfg)
    y_r = wing["root_station"]
    x_ea_root = float(pw.x_at(y_r, wing["elastic_axis"]))
    x_ht_root = float(ph.x_at(0.0, ht["elastic_axis"]))

    xs = np.linspace(0.0, fus["length"], nf + 1)
    taken: set[int] = set()
    i_wing = _snap(xs, x_ea_root, taken)
    i_ht = _snap(xs, x_ht_root, taken)
    if np.any(np.diff(xs) <= 0.0):
        raise StructureError("fuselage attachment stations collide; refine fuselage.n_elements")
    nodes = [[x, 0.0] for x in xs]
    elements: list[_Element] = []
    ks, ms = stiffness_scale, mass_scale

    def fus_mass_per_length(a: float, b: float) -> float:
        overlap = max(0.0, min(b, fus["cabin_end"]) - max(a, fus["cabin_start"]))
        cabin = fus["cabin_end"] - fus["cabin_start"]
        total = (fus["structure_mass"] * (b - a) / fus["length"]
                 + fus["payload_mass"] * overlap / cabin)
        return 0.5 * total / (b - a)

    for i in range(nf):
        elements.append(_Element(i, i + 1, 0.5 * fus["ei"] * ks, 0.0,
                                 fus_mass_per_length(xs[i], xs[i + 1]) * ms, 0.0, 0.0,
                                 "fuselage"))

    def add_beam(root_node: int, pts: np.ndarray, group: str, sec: dict[str, Any],
                 pf: Planform, c_ref: float, m0: float) -> list[int]:
        ids = [root_node]
        for p in pts:
            nodes.append([float(p[0]), float(p[1])])
            ids.append(len(nodes) - 1)
        for a, b in zip(ids[:-1], ids[1:], strict=True):
            pa, pb = np.array(nodes[a]), np.array(nodes[b])
            ym = 0.5 * (pa[1] + pb[1])
            c = float(pf.chord(ym))
            ratio = min(c, c_ref) / c_ref if group == "wing" else c / c_ref
            ei = sec["ei_root"] * ratio ** sec["stiffness_exponent"]
            gj = sec["gj_root"] * ratio ** sec["stiffness_exponent"]
            ey = (pb[1] - pa[1]) / np.hypot(*(pb - pa))
            # streamwise offset of the mass axis, projected on the beam normal
            d = (sec["mass_axis"] - sec["elastic_axis"]) * c * ey
            m = m0 * (c / c_ref) ** sec["mass_exponent"]
            elements.append(_Element(a, b, ei * ks, gj * ks, m, d, m * (sec["gyration_radius"]
                                                                      * c) ** 2, group))
        return ids

    # wing: carry-through then swept outer beam, engine node snapped to its station
    s_w = pw.semispan
    y_ct = np.linspace(0.0, y_r, _N_CARRY_THROUGH + 1)[1:]
    y_out = np.linspace(y_r, s_w, nw + 1)[1:]
    j = int(np.argmin(np.abs(y_out - wing["engine"]["y"])))
    y_out[j] = wing["engine"]["y"]
    tan_ea = pw.tan_sweep(wing["elastic_axis"])
    pts = np.vstack([np.column_stack([np.full_like(y_ct, x_ea_root), y_ct]),
                     np.column_stack([x_ea_root + (y_out - y_r) * tan_ea, y_out])])
    c_r = float(pw.chord(y_r))
    n_before = len(elements)
    ids_w = add_beam(i_wing, pts, "wing", wing, pw, c_r, 1.0)
    _normalise_mass(elements[n_before:], nodes, 0.5 * wing["structure_mass"] * ms)

    # horizontal tail
    y_h = np.linspace(0.0, ph.semispan, nh + 1)[1:]
    tan_h = ph.tan_sweep(ht["elastic_axis"])
    pts_h = np.column_stack([x_ht_root + y_h * tan_h, y_h])
    n_before = len(elements)
    add_beam(i_ht, pts_h, "htail", ht, ph, float(ph.chord(0.0)), 1.0)
    _normalise_mass(elements[n_before:], nodes, 0.5 * ht["structure_mass"] * ms)

    node_arr = np.array(nodes)
    constrained = [(i, 1) for i in range(nf + 1)]
    lumped = []
    for name, item in fus["lumped"].items():
        k = int(np.argmin(np.abs(xs - item["x"])))
        lumped.append({"node": k, "mass": 0.5 * item["mass"] * ms, "x": item["x"], "y": 0.0,
                       "pitch_inertia": 0.5 * item["pitch_inertia"] * ms,
                       "group": f"fuselage:{name}"})
    eng = wing["engine"]
    k_eng = ids_w[1 + _N_CARRY_THROUGH + j]
    lumped.append({"node": k_eng, "mass": eng["mass"] * ms,
                   "x": node_arr[k_eng, 0] + eng["x_offset"], "y": eng["y"],
                   "pitch_inertia": eng["pitch_inertia"] * ms, "group": "wing:engine"})
    info = {"wing_root_node": ids_w[_N_CARRY_THROUGH], "wing_tip_node": ids_w[-1],
            "x_ea_root": x_ea_root, "y_root": y_r, "tan_sweep_ea": tan_ea,
            "engine_node": k_eng, "ht_root_x": x_ht_root}
    return assemble(node_arr, elements, constrained, lumped, info)


def _normalise_mass(elems: list[_Element], nodes: list[list[float]], total: float) -> None:
    """Scale the mass (and rotary inertia) per length of ``elems`` to sum to ``total``."""
    raw = sum(e.m * float(np.hypot(*(np.subtract(nodes[e.n2], nodes[e.n1])))) for e in elems)
    for e in elems:
        e.m *= total / raw
        e.icg *= total / raw


def root_arms(x: Any, y: Any, x_root: float, y_root: float, tan_sweep: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Lever arms of vertical forces and nose-up couples about the wing-root beam axes.

    The root section at ``(x_root, y_root)`` has the elastic-axis direction
    ``e = (sin L, cos L)`` and normal ``n = (cos L, -sin L)``.  A vertical force ``F`` at
    ``(x, y)`` and a nose-up couple ``C`` (about y) give the moment vector
    ``(dy F, -dx F + C)``; bending is its component on ``n`` and torsion on ``e``::

        RBM = F (dy cos L + dx sin L) - C sin L,     RTM = F (dy sin L - dx cos L) + C cos L

    Returns ``(bend_F, bend_C, torsion_F, torsion_C)`` arrays of arms.
    """
    c = 1.0 / math.sqrt(1.0 + tan_sweep**2)
    s = tan_sweep * c
    dx = np.asarray(x, dtype=float) - x_root
    dy = np.asarray(y, dtype=float) - y_root
    ones = np.ones_like(dx)
    return dy * c + dx * s, -s * ones, dy * s - dx * c, c * ones


# --------------------------------------------------------------------------- modal analysis
@dataclass
class Modes:
    """Rigid and elastic modes of a free-free half-model (mean axes).

    ``phi`` has columns [plunge, pitch, elastic 1..n]; the rigid columns are physical (unit CG
    plunge, unit pitch about the CG); the elastic columns are mass-normalised.
    """

    phi: np.ndarray
    omega: np.ndarray            # elastic circular frequencies (rad/s)
    mass: float                  # half-aircraft mass
    pitch_inertia: float         # half-aircraft pitch inertia about the CG
    x_cg: float
    descriptions: list[str]
    energy: list[dict[str, float]]


def rigid_modes(model: BeamModel, x_cg: float) -> np.ndarray:
    """Exact plunge (w = 1) and pitch-about-CG (w = -(x - x_cg), r_y = 1) vectors."""
    phi = np.zeros((model.n_dof, 2))
    for i, (x, _y) in enumerate(model.nodes):
        if model.dof[i, 0] >= 0:
            phi[model.dof[i, 0], 0] = 1.0
            phi[model.dof[i, 0], 1] = -(x - x_cg)
        if model.dof[i, 2] >= 0:
            phi[model.dof[i, 2], 1] = 1.0
    return phi


_ORDINAL = ("1st", "2nd", "3rd")
_LABEL = {"wing_bending": "wing bending", "wing_torsion": "wing torsion",
          "fuselage_bending": "fuselage vertical bending", "htail_bending": "HT bending",
          "htail_torsion": "HT torsion", "fuselage_torsion": "fuselage torsion"}


def modal_analysis(model: BeamModel, n_modes: int) -> Modes:
    """Free-free eigen-analysis; keep ``n_modes`` elastic modes above the two rigid ones.

    Raises
    ------
    StructureError
        If ``n_modes`` exceeds the elastic modes available or the rigid modes do not separate.
    """
    n_avail = model.n_dof - 2
    if not 0 <= n_modes <= n_avail:
        raise StructureError(f"n_modes must be in [0, {n_avail}], got {n_modes}")
    mass = float(model.mass_m.sum())
    x_cg = float(model.mass_m @ model.mass_xy[:, 0] / mass)
    phi_r = rigid_modes(model, x_cg)
    lam, vec = eigh(model.K, model.M)
    scale = max(abs(lam[-1]), 1.0)
    if abs(lam[0]) > 1e-8 * scale or abs(lam[1]) > 1e-8 * scale or lam[2] < 1e-6 * scale * 1e-3:
        raise StructureError(f"rigid-body modes do not separate: first eigenvalues {lam[:3]}")
    vec_e = vec[:, 2:2 + n_modes]
    omega = np.sqrt(lam[2:2 + n_modes])
    for j in range(vec_e.shape[1]):          # deterministic sign: largest component positive
        k = int(np.argmax(np.abs(vec_e[:, j])))
        if vec_e[k, j] < 0:
            vec_e[:, j] *= -1.0
    energy, desc = [], []
    counters: dict[str, int] = {}
    for j in range(vec_e.shape[1]):
        v = vec_e[:, j]
        parts = {g: float(v @ Kg @ v) for g, Kg in model.K_groups.items()}
        total = sum(parts.values()) or 1.0
        frac = {g: p / total for g, p in sorted(parts.items()) if p / total > 1e-6}
        energy.append(frac)
        ranked = sorted(frac, key=frac.get, reverse=True)
        main = ranked[0]
        counters[main] = counters.get(main, 0) + 1
        n = counters[main]
        label = f"{_ORDINAL[n - 1] if n <= 3 else f'{n}th'} {_LABEL.get(main, main)}"
        if len(ranked) > 1 and frac[ranked[1]] > 0.25:
            label += f" + {_LABEL.get(ranked[1], ranked[1])}"
        desc.append(label)
    phi = np.hstack([phi_r, vec_e])
    iy = float(phi_r[:, 1] @ model.M @ phi_r[:, 1])
    return Modes(phi=phi, omega=omega, mass=mass, pitch_inertia=iy, x_cg=x_cg,
                 descriptions=desc, energy=energy)


# --------------------------------------------------------------------------- verification helper
def cantilever_frequencies(
    ei: float, gj: float, m: float, ip: float, length: float, n_elements: int = 20
) -> tuple[float, float]:
    """First bending and first torsion frequency (Hz) of a uniform clamped beam.

    Uses the same element formulation as the aircraft model.  Analytic references:
    ``f_b = (1.8751)^2 sqrt(EI / (m L^4)) / (2 pi)`` and ``f_t = (pi/2) sqrt(GJ/(I_p L^2))/(2 pi)``.

    Parameters
    ----------
    ei, gj : float
        Bending and torsion stiffness (N m^2), > 0.
    m, ip : float
        Mass (kg/m) and polar mass moment of inertia (kg m) per unit length, > 0.
    length : float
        Beam length (m), > 0.
    n_elements : int
        Number of elements (>= 2).
    """
    for name, val in (("ei", ei), ("gj", gj), ("m", m), ("ip", ip), ("length", length)):
        if not (np.isfinite(val) and val > 0):
            raise StructureError(f"{name} must be a positive finite number, got {val!r}")
    if int(n_elements) < 2:
        raise StructureError(f"n_elements must be >= 2, got {n_elements!r}")
    ys = np.linspace(0.0, length, int(n_elements) + 1)
    nodes = np.column_stack([np.zeros_like(ys), ys])
    elems = [_Element(i, i + 1, ei, gj, m, 0.0, ip, "beam") for i in range(len(ys) - 1)]
    model = assemble(nodes, elems, [(0, 0), (0, 1), (0, 2)], [])
    lam, vec = eigh(model.K, model.M)
    twist_dofs = model.dof[1:, 2]
    f_b = f_t = math.nan
    for lam_i, v in zip(lam, vec.T, strict=True):
        torsional = np.sum(v[twist_dofs] ** 2) > 0.5 * np.sum(v**2)
        f = math.sqrt(max(lam_i, 0.0)) / (2 * math.pi)
        if torsional and math.isnan(f_t):
            f_t = f
        if not torsional and math.isnan(f_b):
            f_b = f
    return f_b, f_t
