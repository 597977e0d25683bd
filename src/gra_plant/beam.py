"""Finite-element beams: two-node Euler-Bernoulli bending and St-Venant torsion elements.

Each node carries three global degrees of freedom ``(w, r_x, r_y)``: the vertical displacement
(z up) and the small rotations about the aircraft x (aft) and y (starboard) axes, so a swept
element couples bending and streamwise pitch exactly.  For an element along the in-plane unit
vector ``e = (e_x, e_y)`` the local bending slope and twist are ``b = e_y r_x - e_x r_y`` and
``theta = e_x r_x + e_y r_y`` (``r_y`` is nose-up pitch; twist is leading-edge up).  Bending
uses cubic Hermite deflection, torsion a linear twist.

The element energies are the textbook ones::

    U = 1/2 int EI (w'')^2 + GJ (theta')^2 ds
    T = 1/2 int m (w_dot - d theta_dot)^2 + I_cg theta_dot^2 ds

(``d``: mass axis aft of the elastic axis), integrated by 4-point Gauss quadrature so that the
mass matrix is the exact consistent one.  The mass is kept as a set of *mass points* (Gauss
points and lumped masses with their vertical-displacement rows), which gives the mass matrix
``M = R^T diag(m) R + R_r^T diag(I) R_r`` and, with the same data, the inertial loads for
force-summation load recovery.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
_GAUSS_X = 0.5 * (_GAUSS_X + 1.0)
_GAUSS_W = 0.5 * _GAUSS_W


class StructureError(ValueError):
    """A structural model cannot be built from the given data; the message says why."""


@dataclass
class Element:
    """A uniform two-node beam element between nodes ``n1`` and ``n2``."""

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
    elements: list[Element]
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

    def element_direction(self, e: Element) -> tuple[float, float, float]:
        p1, p2 = self.nodes[e.n1], self.nodes[e.n2]
        L = float(np.hypot(*(p2 - p1)))
        return (p2[0] - p1[0]) / L, (p2[1] - p1[1]) / L, L

    def gather(self, e: Element) -> tuple[np.ndarray, np.ndarray]:
        """``(T, G)``: local-from-global rotation of a node and the (6, n) element gather.

        ``G`` maps the free DOFs to the element's global node DOFs, rotated to the local
        ``(w, b, theta)`` of each node.
        """
        ex, ey, _ = self.element_direction(e)
        T = np.array([[1.0, 0, 0], [0, ey, -ex], [0, ex, ey]])
        G = np.zeros((6, self.n_dof))
        for k, node in enumerate((e.n1, e.n2)):
            for j in range(3):
                col = self.dof[node, j]
                if col >= 0:
                    G[3 * k: 3 * k + 3, col] += T[:, j]
        return T, G

    def point_rows(self, ie: int, xi: float) -> np.ndarray:
        """Rows (3, n) giving ``(w, r_x, r_y)`` on element ``ie`` at local ``xi`` in [0, 1]."""
        e = self.elements[ie]
        T, G = self.gather(e)
        S = _local_shape(xi, self.element_direction(e)[2])  # (3, 6) local (w, b, theta)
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


@dataclass
class _MassPoints:
    """Mass points and rotary inertias as they are collected, element by element."""

    m: list[float] = field(default_factory=list)
    xy: list[Any] = field(default_factory=list)
    rows: list[np.ndarray] = field(default_factory=list)
    group: list[str] = field(default_factory=list)
    inertia: list[float] = field(default_factory=list)
    axis: list[list[float]] = field(default_factory=list)
    rot_rows: list[np.ndarray] = field(default_factory=list)
    rot_xy: list[Any] = field(default_factory=list)

    def add_mass(self, m: float, xy: Any, row: np.ndarray, group: str) -> None:
        self.m.append(m)
        self.xy.append(xy)
        self.rows.append(row)
        self.group.append(group)

    def add_inertia(self, inertia: float, axis: list[float], row: np.ndarray, xy: Any) -> None:
        self.inertia.append(inertia)
        self.axis.append(axis)
        self.rot_rows.append(row)
        self.rot_xy.append(xy)

    def store(self, model: BeamModel) -> None:
        """Write the points into ``model`` and form its mass matrix from them."""
        count = model.n_dof
        model.mass_m = np.array(self.m)
        model.mass_xy = np.array(self.xy).reshape(-1, 2)
        model.mass_rows = np.array(self.rows).reshape(-1, count)
        model.mass_group = self.group
        model.rot_inertia = np.array(self.inertia)
        model.rot_axis = np.array(self.axis).reshape(-1, 2)
        model.rot_rows = np.array(self.rot_rows).reshape(-1, count)
        model.rot_xy = np.array(self.rot_xy).reshape(-1, 2)
        model.M = (model.mass_rows.T * model.mass_m) @ model.mass_rows
        if model.rot_inertia.size:
            model.M += (model.rot_rows.T * model.rot_inertia) @ model.rot_rows
        model.M = 0.5 * (model.M + model.M.T)


def _number_dofs(n_nodes: int, constrained: list[tuple[int, int]]) -> tuple[np.ndarray, int]:
    """Free-DOF index of each node component (-1 where constrained) and their count."""
    dof = -np.ones((n_nodes, 3), dtype=int)
    fixed = set(constrained)
    count = 0
    for i in range(n_nodes):
        for j in range(3):
            if (i, j) not in fixed:
                dof[i, j] = count
                count += 1
    return dof, count


def _add_element(model: BeamModel, ie: int, e: Element, points: _MassPoints) -> None:
    """Add element ``ie``'s stiffness (total and per group) and its Gauss mass points."""
    ex, ey, L = model.element_direction(e)
    if L <= 0.0:
        raise StructureError(f"element {ie} ({e.group}) has zero length")
    _, G = model.gather(e)
    count = model.n_dof
    model.K += G.T @ _element_stiffness(L, e.ei, e.gj) @ G
    model.K_groups.setdefault(e.group + "_bending", np.zeros((count, count)))
    model.K_groups.setdefault(e.group + "_torsion", np.zeros((count, count)))
    model.K_groups[e.group + "_bending"] += G.T @ _element_stiffness(L, e.ei, 0.0) @ G
    model.K_groups[e.group + "_torsion"] += G.T @ _element_stiffness(L, 0.0, e.gj) @ G
    p1 = model.nodes[e.n1]
    normal = np.array([ey, -ex])            # in-plane normal, aft for a starboard wing
    for xi, wg in zip(_GAUSS_X, _GAUSS_W, strict=True):
        S = _local_shape(xi, L) @ G
        pos = p1 + xi * (model.nodes[e.n2] - p1)
        points.add_mass(e.m * L * wg, pos + e.d * normal, S[0] - e.d * S[2], e.group)
        if e.icg > 0.0:
            points.add_inertia(e.icg * L * wg, [ex, ey], S[2], pos)


def _add_lumped(model: BeamModel, item: dict[str, Any], points: _MassPoints) -> None:
    """Add a point mass rigidly offset from its node (and its pitch inertia)."""
    node, dof, count = item["node"], model.dof, model.n_dof
    dx = item["x"] - model.nodes[node, 0]
    dy = item["y"] - model.nodes[node, 1]
    row = np.zeros(count)
    for j, coef in ((0, 1.0), (1, dy), (2, -dx)):   # w + r_x dy - r_y dx (rigid offset)
        if dof[node, j] >= 0:
            row[dof[node, j]] += coef
    points.add_mass(item["mass"], [item["x"], item["y"]], row, item["group"])
    if item.get("pitch_inertia", 0.0) > 0.0 and dof[node, 2] >= 0:
        rrow = np.zeros(count)
        rrow[dof[node, 2]] = 1.0
        points.add_inertia(item["pitch_inertia"], [0.0, 1.0], rrow, [item["x"], item["y"]])


def assemble(
    nodes: np.ndarray,
    elements: list[Element],
    constrained: list[tuple[int, int]],
    lumped: list[dict[str, Any]],
    info: dict[str, Any] | None = None,
) -> BeamModel:
    """Assemble K and the mass points of a beam structure.

    Parameters
    ----------
    nodes : ndarray (N, 2)
        Node positions (x, y).
    elements : list of Element
    constrained : list of (node, component)
        Removed DOFs (component 0 w, 1 r_x, 2 r_y).
    lumped : list of dict
        Point masses: ``node``, ``mass``, ``x``, ``y`` (position, rigidly offset from the node),
        ``pitch_inertia`` (about y), ``group``.

    Raises
    ------
    StructureError
        If an element has zero length.
    """
    dof, count = _number_dofs(nodes.shape[0], constrained)
    model = BeamModel(
        nodes=nodes, elements=elements, dof=dof, K=np.zeros((count, count)),
        M=np.zeros((count, count)), K_groups={}, mass_m=np.zeros(0), mass_xy=np.zeros((0, 2)),
        mass_rows=np.zeros((0, count)), mass_group=[], rot_inertia=np.zeros(0),
        rot_axis=np.zeros((0, 2)), rot_rows=np.zeros((0, count)), rot_xy=np.zeros((0, 2)),
        info=dict(info or {}),
    )
    points = _MassPoints()
    for ie, e in enumerate(elements):
        _add_element(model, ie, e, points)
    for item in lumped:
        _add_lumped(model, item, points)
    points.store(model)
    return model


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
    elems = [Element(i, i + 1, ei, gj, m, 0.0, ip, "beam") for i in range(len(ys) - 1)]
    model = assemble(nodes, elems, [(0, 0), (0, 1), (0, 2)], [])
    # Imported here: validating a configuration needs this module, not scipy (0.1-0.3 s).
    from scipy.linalg import eigh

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
