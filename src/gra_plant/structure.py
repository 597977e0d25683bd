"""Finite-element beam model of the symmetric half-aircraft and its normal modes.

The fuselage, the wing and the horizontal tail are beams of the elements of
:mod:`gra_plant.beam` (Euler-Bernoulli bending, St-Venant torsion, consistent mass as mass
points); this module lays out the aircraft's mesh from a configuration and computes its modes.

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

from gra_plant.beam import BeamModel, Element, StructureError, assemble, cantilever_frequencies

__all__ = ["Planform", "planform_from", "BeamModel", "StructureError", "assemble",
           "available_elastic_modes", "build_half_model", "root_arms", "Modes", "rigid_modes",
           "modal_analysis", "cantilever_frequencies"]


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
    ks, ms = stiffness_scale, mass_scale
    y_r = wing["root_station"]
    x_ea_root = float(pw.x_at(y_r, wing["elastic_axis"]))
    x_ht_root = float(ph.x_at(0.0, ht["elastic_axis"]))
    xs, i_wing, i_ht = _fuselage_stations(fus["length"], nf, x_ea_root, x_ht_root)
    mesh = _Mesh([[x, 0.0] for x in xs], _fuselage_elements(fus, xs, ks, ms))
    pts, j_eng, tan_ea = _wing_stations(wing, pw, nw, x_ea_root)
    ids_w = mesh.add_beam(i_wing, pts, "wing", wing, pw, float(pw.chord(y_r)), ks,
                          0.5 * wing["structure_mass"] * ms)
    y_h = np.linspace(0.0, ph.semispan, nh + 1)[1:]
    pts_h = np.column_stack([x_ht_root + y_h * ph.tan_sweep(ht["elastic_axis"]), y_h])
    mesh.add_beam(i_ht, pts_h, "htail", ht, ph, float(ph.chord(0.0)), ks,
                  0.5 * ht["structure_mass"] * ms)
    node_arr = np.array(mesh.nodes)
    k_eng = ids_w[1 + _N_CARRY_THROUGH + j_eng]
    info = {"wing_root_node": ids_w[_N_CARRY_THROUGH], "wing_tip_node": ids_w[-1],
            "x_ea_root": x_ea_root, "y_root": y_r, "tan_sweep_ea": tan_ea,
            "engine_node": k_eng, "ht_root_x": x_ht_root}
    return assemble(node_arr, mesh.elements, [(i, 1) for i in range(nf + 1)],
                    _lumped_masses(fus, wing["engine"], xs, node_arr, k_eng, ms), info)


def _fuselage_stations(length: float, nf: int, x_wing: float, x_tail: float
                       ) -> tuple[np.ndarray, int, int]:
    """Fuselage node stations with nodes snapped to the wing and tail roots (and their index).

    Raises
    ------
    StructureError
        If the two attachments fall on the same or crossing stations.
    """
    xs = np.linspace(0.0, length, nf + 1)
    taken: set[int] = set()
    i_wing = _snap(xs, x_wing, taken)
    i_ht = _snap(xs, x_tail, taken)
    if np.any(np.diff(xs) <= 0.0):
        raise StructureError("fuselage attachment stations collide; refine fuselage.n_elements")
    return xs, i_wing, i_ht


def _fuselage_mass_per_length(fus: dict[str, Any], a: float, b: float) -> float:
    """Half the structure plus the payload (spread over the cabin) between ``a`` and ``b``."""
    overlap = max(0.0, min(b, fus["cabin_end"]) - max(a, fus["cabin_start"]))
    cabin = fus["cabin_end"] - fus["cabin_start"]
    total = (fus["structure_mass"] * (b - a) / fus["length"]
             + fus["payload_mass"] * overlap / cabin)
    return 0.5 * total / (b - a)


def _fuselage_elements(fus: dict[str, Any], xs: np.ndarray, ks: float, ms: float
                       ) -> list[Element]:
    """Bending-only fuselage elements between the stations ``xs`` (half stiffness)."""
    return [Element(i, i + 1, 0.5 * fus["ei"] * ks, 0.0,
                    _fuselage_mass_per_length(fus, xs[i], xs[i + 1]) * ms, 0.0, 0.0, "fuselage")
            for i in range(xs.size - 1)]


def _wing_stations(wing: dict[str, Any], pw: Planform, nw: int, x_ea_root: float
                   ) -> tuple[np.ndarray, int, float]:
    """Wing nodes: the carry-through box, then the swept outer beam with the engine station.

    Returns the node points, the outer-beam index of the engine node and the tangent of the
    elastic-axis sweep.
    """
    y_r = wing["root_station"]
    y_ct = np.linspace(0.0, y_r, _N_CARRY_THROUGH + 1)[1:]
    y_out = np.linspace(y_r, pw.semispan, nw + 1)[1:]
    j = int(np.argmin(np.abs(y_out - wing["engine"]["y"])))
    y_out[j] = wing["engine"]["y"]
    tan_ea = pw.tan_sweep(wing["elastic_axis"])
    pts = np.vstack([np.column_stack([np.full_like(y_ct, x_ea_root), y_ct]),
                     np.column_stack([x_ea_root + (y_out - y_r) * tan_ea, y_out])])
    return pts, j, tan_ea


def _beam_element(nodes: list[list[float]], a: int, b: int, group: str, sec: dict[str, Any],
                  pf: Planform, c_ref: float, ks: float) -> Element:
    """Element ``a``-``b`` of a lifting-surface beam, its properties scaled with the chord.

    The mass is per unit reference mass; :func:`_normalise_mass` scales it afterwards.
    """
    pa, pb = np.array(nodes[a]), np.array(nodes[b])
    c = float(pf.chord(0.5 * (pa[1] + pb[1])))
    ratio = min(c, c_ref) / c_ref if group == "wing" else c / c_ref
    ei = sec["ei_root"] * ratio ** sec["stiffness_exponent"]
    gj = sec["gj_root"] * ratio ** sec["stiffness_exponent"]
    ey = (pb[1] - pa[1]) / np.hypot(*(pb - pa))
    # streamwise offset of the mass axis, projected on the beam normal
    d = (sec["mass_axis"] - sec["elastic_axis"]) * c * ey
    m = (c / c_ref) ** sec["mass_exponent"]
    return Element(a, b, ei * ks, gj * ks, m, d, m * (sec["gyration_radius"] * c) ** 2, group)


@dataclass
class _Mesh:
    """Nodes and elements of the half-model as they are laid out."""

    nodes: list[list[float]]
    elements: list[Element] = field(default_factory=list)

    def add_beam(self, root_node: int, pts: np.ndarray, group: str, sec: dict[str, Any],
                 pf: Planform, c_ref: float, ks: float, mass: float) -> list[int]:
        """Chain nodes at ``pts`` from ``root_node`` with elements of total ``mass``.

        Returns the node indices, ``root_node`` first.
        """
        ids = [root_node]
        for p in pts:
            self.nodes.append([float(p[0]), float(p[1])])
            ids.append(len(self.nodes) - 1)
        first = len(self.elements)
        for a, b in zip(ids[:-1], ids[1:], strict=True):
            self.elements.append(_beam_element(self.nodes, a, b, group, sec, pf, c_ref, ks))
        _normalise_mass(self.elements[first:], self.nodes, mass)
        return ids


def _lumped_masses(fus: dict[str, Any], eng: dict[str, Any], xs: np.ndarray,
                   nodes: np.ndarray, k_eng: int, ms: float) -> list[dict[str, Any]]:
    """The fuselage's lumped items (half of each, on the nearest station) and the engine."""
    lumped = []
    for name, item in fus["lumped"].items():
        k = int(np.argmin(np.abs(xs - item["x"])))
        lumped.append({"node": k, "mass": 0.5 * item["mass"] * ms, "x": item["x"], "y": 0.0,
                       "pitch_inertia": 0.5 * item["pitch_inertia"] * ms,
                       "group": f"fuselage:{name}"})
    lumped.append({"node": k_eng, "mass": eng["mass"] * ms,
                   "x": nodes[k_eng, 0] + eng["x_offset"], "y": eng["y"],
                   "pitch_inertia": eng["pitch_inertia"] * ms, "group": "wing:engine"})
    return lumped


def _normalise_mass(elems: list[Element], nodes: list[list[float]], total: float) -> None:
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

    @property
    def generalised_stiffness(self) -> np.ndarray:
        """``Kbar = diag(0, 0, omega^2)``: the rigid modes carry no stiffness."""
        return np.diag(np.concatenate([[0.0, 0.0], self.omega**2]))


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


def _describe_modes(model: BeamModel, vec_e: np.ndarray
                    ) -> tuple[list[dict[str, float]], list[str]]:
    """Strain-energy shares of each elastic mode by stiffness group, and a name from them.

    A mode is named after its largest share ("2nd wing bending"), with the second one added
    when it holds more than a quarter of the energy.
    """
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
    return energy, desc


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
    # Imported here: validating a configuration needs this module, not scipy (0.1-0.3 s).
    from scipy.linalg import eigh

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
    energy, desc = _describe_modes(model, vec_e)
    phi = np.hstack([phi_r, vec_e])
    iy = float(phi_r[:, 1] @ model.M @ phi_r[:, 1])
    return Modes(phi=phi, omega=omega, mass=mass, pitch_inertia=iy, x_cg=x_cg,
                 descriptions=desc, energy=energy)
