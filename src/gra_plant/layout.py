"""The state vector of the Eq. (1) model: names, units and where each block sits.

In order: the rigid and elastic coordinates ``x_a, xi = [z_a, theta, eta]``, their rates
(``x_a_dot`` is the surge ``u``), the Roger lag states of the structural columns, of the three
surfaces and of the gust groups, the Pade states of the gust penetration and of the tail
downwash, and the four measurement filters (``filt_*``).
"""

from __future__ import annotations

from dataclasses import dataclass

from gra_contract.topics import SURFACES

#: The signals behind the measurement filters, in the order of the ``filt_*`` states.
FILTERED = ("a_z", "a_z_wing", "rbm", "rtm")


@dataclass(frozen=True)
class StateLayout:
    """Block sizes of the state vector and the index (or slice) of each block.

    ``n`` generalised coordinates (``z_a``, ``theta`` and the elastic modes), ``ng`` gust
    groups (the wing groups, then the tail), ``n_gd`` gust-delay and ``n_dw`` downwash-delay
    states.
    """

    n: int
    ng: int
    n_gd: int
    n_dw: int

    @property
    def size(self) -> int:
        return self.f + len(FILTERED)

    @property
    def xa(self) -> int:
        return 0

    @property
    def xi(self) -> slice:
        return slice(1, 1 + self.n)

    @property
    def u(self) -> int:
        return 1 + self.n

    @property
    def xd(self) -> slice:
        return slice(2 + self.n, 2 + 2 * self.n)

    @property
    def ls(self) -> slice:
        """Lag states of the structural columns."""
        return slice(2 + 2 * self.n, 2 + 3 * self.n)

    @property
    def lc(self) -> slice:
        """Lag states of the control columns."""
        return slice(2 + 3 * self.n, 5 + 3 * self.n)

    @property
    def lg(self) -> slice:
        """Lag states of the gust groups."""
        return slice(5 + 3 * self.n, 5 + 3 * self.n + self.ng)

    @property
    def gd(self) -> slice:
        start = self.lg.stop
        return slice(start, start + self.n_gd)

    @property
    def dw(self) -> slice:
        start = self.gd.stop
        return slice(start, start + self.n_dw)

    @property
    def f(self) -> int:
        """Index of the first measurement filter."""
        return self.dw.stop

    def names(self) -> list[str]:
        ne = self.n - 2
        names = ["x_a", "z_a", "theta"] + [f"eta_{i + 1}" for i in range(ne)]
        names += ["x_a_dot", "z_a_dot", "q"] + [f"eta_dot_{i + 1}" for i in range(ne)]
        names += ["lag_z_a_dot", "lag_theta"] + [f"lag_eta_{i + 1}" for i in range(ne)]
        names += [f"lag_{s}" for s in SURFACES]
        names += [f"lag_gust_wing_{i + 1}" for i in range(self.ng - 1)] + ["lag_gust_tail"]
        names += [f"gust_delay_{i + 1}" for i in range(self.n_gd)]
        names += [f"downwash_delay_{i + 1}" for i in range(self.n_dw)]
        return names + [f"filt_{s}" for s in FILTERED]

    def units(self) -> list[str]:
        ne = self.n - 2
        return ["m", "m", "rad"] + ["kg^0.5 m"] * ne + ["m/s", "m/s", "rad/s"] \
            + ["kg^0.5 m/s"] * ne + ["m", "rad"] + ["kg^0.5 m"] * ne + ["rad"] * 3 \
            + ["m/s"] * self.ng + ["m/s"] * self.n_gd + ["rad"] * self.n_dw \
            + ["m/s^2", "m/s^2", "N m", "N m"]
