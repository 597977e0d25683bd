"""Counter an identified oscillatory failure (OFC) with the healthy surfaces.

Once the diagnosis (``/gra/observer/diagnosis``) has identified an oscillation
``d_s(t) = A sin(2 pi f t + phi)`` on surface ``s``, its steady-state effect on the wing-root
bending moment is known from the design model.  With ``z = exp(j 2 pi f dt)`` and the sampled
loop ``xi[k+1] = A_cl xi[k] + Gam_u u_ff[k] + Gam_f d[k]`` of :mod:`gra_design.design_model`,
closed by the FTC's law at its initial gains (Theorem 2: the reference LQR ``u = G xi`` through
the allocation, with a solid OFC's surface dead and ignoring its servo), the complex load
amplitudes are::

    Y = H_u(f) U + H_f,s(f) D,      H_. = C_y (z I - A_cl)^-1 Gam_.

for a counter-command ``u_ff,h(t) = Re(U_h e^{j w t})`` on the surfaces ``h`` used and
``d_s = Re(D e^{j w t})``, ``D = A e^{j (phi - pi/2)}``.  The counter-command minimises the
weighted load amplitude (:data:`LOAD_WEIGHTS`) plus an effort term -- regularised least
squares, the harmonic disturbance-rejection form of feedforward cancellation (Bodson, Sacks
and Khosla, *IEEE TAC* 39(9), 1994)::

    U = -(H^H W H + rho I)^-1 H^H W H_f,s D

over the healthy surfaces (a solid OFC ignores its own commands; a liquid one is cancelled by
its own surface too).  The servo is part of ``A_cl``, so its lag at ``f`` is compensated.  The
rate the counter-command asks of each surface, ``|S(f) U_h| 2 pi f`` with ``S`` the servo
response, is kept below ``rate_share`` of the rate limit by scaling ``U`` down, so the feedback
keeps the rest.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gra_contract.topics import DIAGNOSIS_PER_SURFACE, FAULT_KINDS
from gra_design.design_model import DesignModel
from gra_design.linear import DesignError

#: Outputs whose oscillation the counter-command minimises, and their weights (1/N m): the
#: RBM alone (the paper's claim).  Any weight on the RTM as well (tried down to 1/50 of the
#: RBM's) asked ria for a 7 Hz amplitude far beyond its rate limit: cancelling roa's torsion
#: needs the aileron next to it, and the rate-scaled remainder cancelled neither moment.
LOAD_WEIGHTS: dict[str, float] = {"rbm": 1.0 / 1e5}


class CounterError(DesignError):
    """The counter-command cannot be computed; the message says why."""


class OscillationCounter:
    """Counter-commands for an identified OFC (module docstring).

    Parameters
    ----------
    dm : DesignModel
    dt : float
        Step (s).
    max_rate : float
        Surface rate limit (rad/s).
    rate_share : float
        Share of the rate limit the counter-command may take, in (0, 1].
    effort : float
        Effort weight ``rho`` (1/rad^2 in the units of the weighted loads).
    """

    def __init__(self, dm: DesignModel, dt: float, max_rate: float, rate_share: float = 0.6,
                 effort: float = 1e-3, feedback: tuple[np.ndarray, np.ndarray, float] | None
                 = None) -> None:
        if not 0.0 < rate_share <= 1.0:
            raise CounterError(f"rate_share must be in (0, 1], got {rate_share!r}")
        sd = dm.sampled(dt)
        self.dt = float(dt)
        self.Phi, self.Gam_u, self.Gam_f = sd.Phi, sd.Gam_u, sd.Gam_f
        self.servo_index = list(range(dm.sa.start, dm.sa.stop)) if dm.n_a else []
        self.feedback = feedback
        rows = []
        for name, w in LOAD_WEIGHTS.items():
            c, _ = dm.output_map(name)
            rows.append(w * c)
        self.C = np.array(rows)
        self.a = sd.a  # servo step factor: delta[k+1] = a delta[k] + (1 - a) u[k]
        self.max_rate = float(max_rate)
        self.rate_share = float(rate_share)
        self.effort = float(effort)
        self._key: tuple[int, int, float] | None = None
        self._K = np.zeros(dm.n_u, dtype=complex)
        self.reset()

    def reset(self) -> None:
        """No oscillation countered yet."""
        self.engaged: tuple[int, int] | None = None  # (surface, kind) being countered

    @classmethod
    def for_ftc(cls, designed: Any) -> OscillationCounter:
        """The counter of an FTC design (:class:`gra_controller.adaptive.FTCDesign`): its
        servo's rate limit, its rate share, and its law at the initial gains as feedback."""
        dm, p = designed.dm, designed.params
        return cls(dm, designed.dt, dm.servo.max_rate, p.counter_rate_share,
                   feedback=(designed.reference.G, designed.N_alloc, p.alloc_eps))

    def respond(self, diagnosis: np.ndarray, confidence: float, l_list: list[float],
                f_list: list[float], t: float) -> list[float] | None:
        """The counter-command at time ``t`` of an OFC the diagnosis fields ``diagnosis``
        identify with at least ``confidence``, or ``None``.  Once engaged, the counter holds
        while the diagnosis still names that oscillation on that surface, whatever the
        confidence of a window: a dip below ``confidence`` (a sister hypothesis close for an
        evaluation, the kind still shown) would switch the counter off and on again within
        0.1 s, and the switching transient excites the loads it is there to cut.

        The oscillation is then handled by the counter-command instead of the FTC's fault
        compensation: ``f_s`` is set to 0 (the sine has no mean; compensating the estimator's
        lagging copy of it moved the other surfaces out of phase), and a solid OFC's surface is
        treated as dead (``l_s = 0``: it ignores commands).  ``l_list``, ``f_list`` are changed
        in place.
        """
        n = len(DIAGNOSIS_PER_SURFACE)
        liquid, solid_code = FAULT_KINDS["ofc_liquid"], FAULT_KINDS["ofc_solid"]
        if max(diagnosis[::n].tolist()) < liquid:  # the usual case: no oscillation named
            self.engaged = None
            return None
        for s in range(len(l_list)):
            # the surface's motion (amplitude, not amplitude_fault) is what loads the wing
            kind, conf, _, _, amp, freq, phase, *_ = diagnosis[n * s : n * (s + 1)].tolist()
            named = (s, int(kind))
            if int(kind) in (liquid, solid_code) and (conf >= confidence
                                                      or named == self.engaged):
                self.engaged = named
                solid = int(kind) == solid_code
                f_list[s] = 0.0
                if solid:
                    l_list[s] = 0.0
                return self.command(s, solid, amp, freq, phase, t)
        self.engaged = None
        return None

    def gains(self, surface: int, solid: bool, f: float) -> np.ndarray:
        """``K`` (complex, one per surface) with ``U = K D`` (module docstring), cached until
        the surface, the kind or the frequency (to 0.1 %) changes."""
        key = (surface, int(solid), round(math.log(f) * 1000.0))
        if key == self._key:
            return self._K
        z = complex(math.cos(2 * math.pi * f * self.dt), math.sin(2 * math.pi * f * self.dt))
        n = self.Phi.shape[0]
        rhs = np.column_stack([self.Gam_u, self.Gam_f[:, surface]])
        X = np.linalg.solve(z * np.eye(n) - self._closed_loop(surface, solid),
                            rhs.astype(complex))
        Y = self.C @ X
        Hu, Hf = Y[:, :-1], Y[:, -1]
        use = [h for h in range(Hu.shape[1]) if not (solid and h == surface)]
        H = Hu[:, use]
        G = H.conj().T @ H + self.effort * np.eye(len(use))
        K = np.zeros(Hu.shape[1], dtype=complex)
        K[use] = -np.linalg.solve(G, H.conj().T @ Hf)
        self._key, self._K = key, K
        return K

    def _closed_loop(self, surface: int, solid: bool) -> np.ndarray:
        """The loop matrix the counter-command acts on: ``Phi`` closed by the feedback
        ``u = A_l G xi`` (the reference-model law on an exact estimate, through the allocation
        ``A_l`` with the OFC surface dead if solid), and a solid surface ignoring its servo."""
        A = self.Phi.copy()
        if solid and self.servo_index:
            A[:, self.servo_index[surface]] -= self.Gam_f[:, surface]
        if self.feedback is None:
            return A
        G, N, eps = self.feedback
        l_vec = np.ones(N.shape[0])
        if solid:
            l_vec[surface] = 0.0
        L = np.diag(l_vec)
        A_l = np.linalg.solve(L @ N @ L + np.diag(np.diag(N) * eps * (1.0 - l_vec) ** 2), L @ N)
        return A + self.Gam_u @ A_l @ G

    def command(self, surface: int, solid: bool, amplitude: float, frequency: float,
                phase: float, t: float) -> list[float]:
        """The counter-command at time ``t`` (rad, one per surface), rate-limited.

        Raises
        ------
        CounterError
            If the frequency is not positive or not below Nyquist.
        """
        if not 0.0 < frequency < 0.5 / self.dt:
            raise CounterError(f"frequency must be in (0, {0.5 / self.dt:g}) Hz, got "
                               f"{frequency!r}")
        K = self.gains(surface, solid, frequency)
        U = K * (amplitude * complex(math.cos(phase - 0.5 * math.pi),
                                     math.sin(phase - 0.5 * math.pi)))
        w = 2.0 * math.pi * frequency
        z = complex(math.cos(w * self.dt), math.sin(w * self.dt))
        servo = (1.0 - self.a) / (z - self.a) if self.a else 1.0 / z
        rate = np.abs(U * servo) * w
        worst = float(rate.max()) if rate.size else 0.0
        limit = self.rate_share * self.max_rate
        if worst > limit:
            U = U * (limit / worst)
        e = complex(math.cos(w * t), math.sin(w * t))
        return [float((u * e).real) for u in U]
