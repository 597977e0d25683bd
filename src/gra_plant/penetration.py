"""Gust penetration and tail downwash as chains of 2nd-order Pade delays.

The gust ``w_g`` is given at the nose; each wing strip group and the tail see it delayed by
its convection time from the nose (``gust_delay_*`` states), and the tail also sees the wing's
downwash delayed by the wing-tail convection time (``downwash_delay_*``).  Each delay is cut
into sections no longer than ``aero.pade_max_delay``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gra_plant.plant_data import PlantData


def pade_chain(taps: np.ndarray, max_section: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chain of scaled 2nd-order Pade delays ``(1 - sT/2 + s^2T^2/12)/(1 + sT/2 + s^2T^2/12)``.

    Returns ``(A, B, C)``; the delayed signals at the taps (sorted ascending, seconds) are
    ``C x + u`` (each section passes its input through with unit feedthrough).
    """
    sections: list[float] = []
    tap_end: list[int] = []
    prev = 0.0
    for t in taps:
        d = float(t) - prev
        if d > 1e-9:
            n = max(1, math.ceil(d / max_section - 1e-9))
            sections += [d / n] * n
            prev = float(t)
        tap_end.append(len(sections))
    ns = 2 * len(sections)
    A, B = np.zeros((ns, ns)), np.zeros(ns)
    Cs = np.zeros((len(sections), ns))
    for i, T in enumerate(sections):
        blk = slice(2 * i, 2 * i + 2)
        A[blk, blk] = [[0.0, 2.0 / T], [-6.0 / T, -6.0 / T]]
        b = np.array([0.0, 6.0 / T])
        B[blk] = b
        for j in range(i):
            A[blk, :] += np.outer(b, Cs[j])
        Cs[i, 2 * i + 1] = -2.0
    cum = np.cumsum(Cs, axis=0) if len(sections) else np.zeros((0, ns))
    C = np.array([cum[e - 1] if e > 0 else np.zeros(ns) for e in tap_end]).reshape(-1, ns)
    return A, B, C


@dataclass(frozen=True)
class DelayChains:
    """The gust-tap chain (``C_gust`` rows in gust-group order) and the downwash chain."""

    A_gust: np.ndarray
    B_gust: np.ndarray
    C_gust: np.ndarray
    A_downwash: np.ndarray
    B_downwash: np.ndarray
    C_downwash: np.ndarray


def delay_chains(data: PlantData, V: float) -> DelayChains:
    """The Pade chains of the gust taps and of the tail downwash at speed ``V``."""
    max_section = data.cfg["aero"]["pade_max_delay"]
    order = np.argsort(data.gust_x)
    Agd, Bgd, Cgd_sorted = pade_chain(data.gust_x[order] / V, max_section)
    Cgd = np.zeros_like(Cgd_sorted)
    Cgd[order] = Cgd_sorted
    Adw, Bdw, Cdw = pade_chain(np.array([data.wing_tail_distance / V]), max_section)
    return DelayChains(Agd, Bgd, Cgd, Adw, Bdw, Cdw)
