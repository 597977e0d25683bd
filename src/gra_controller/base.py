"""The interface every controller core offers, so the loop can swap FTC, SOF and OL, and the
checks and look-ups their designs share."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np

from gra_contract.config import setting
from gra_contract.topics import REFERENCE_FIELDS, SENSOR_FIELDS, SURFACES
from gra_design.linear import DesignError, as_vector

#: Default command limit (rad): the surface stops.
DEFAULT_U_MAX = math.radians(30.0)

_P = TypeVar("_P")


def command_limit() -> Any:
    """The ``u_max`` field of a controller's parameters: the command limit (rad), > 0."""
    return setting(DEFAULT_U_MAX, dim="angle", gt=0.0)


def checked_vector(name: str, value: object, size: int, error: type[DesignError], *,
                   finite: bool = True) -> np.ndarray:
    """:func:`gra_design.linear.as_vector`, raising the caller's own ``error``."""
    try:
        return as_vector(name, value, size, finite=finite)
    except DesignError as exc:
        raise error(str(exc)) from None


def non_finite_entry(**values: list[float]) -> str | None:
    """``"name[surface] = value"`` for the first non-finite entry of the per-surface lists
    ``values`` (in the order given), or ``None`` when all are finite (one sum each)."""
    for name, vals in values.items():
        if not math.isfinite(sum(vals)):
            bad = next((i for i, v in enumerate(vals) if not math.isfinite(v)), None)
            if bad is not None:
                return f"{name}[{SURFACES[bad]}] = {vals[bad]}"
    return None


def sensor_index(names: Iterable[str]) -> np.ndarray:
    """Positions of the Table 3 sensors ``names`` in the contract's sensor vector."""
    return np.array([SENSOR_FIELDS.index(s) for s in names])


def reference_row(values: Mapping[str, float]) -> np.ndarray:
    """One ``REFERENCE_FIELDS`` row from named values (the contract fixes the order).

    Raises
    ------
    KeyError
        Naming a contract field this controller does not provide.
    """
    missing = [f for f in REFERENCE_FIELDS if f not in values]
    if missing:
        raise KeyError(f"reference row lacks contract field(s) {missing}")
    return np.array([float(values[f]) for f in REFERENCE_FIELDS])


#: :func:`model_row`'s arguments, and which of them goes to each ``REFERENCE_FIELDS`` entry.
_MODEL_ROW_ARGS = ("theta_m", "q_m", "alpha_m", "theta_r", "alpha_r", "x_c_theta", "x_c_alpha")
_MODEL_ROW = [_MODEL_ROW_ARGS.index(f) for f in REFERENCE_FIELDS]
_IN_ORDER = _MODEL_ROW == list(range(len(_MODEL_ROW)))


def model_row(theta_m: float, q_m: float, alpha_m: float, r: list[float],
              x_c: list[float], head: tuple[float, ...] = ()) -> np.ndarray:
    """:func:`reference_row` of a controller with a reference model, from positional values
    (the per-step form: no mapping to build); ``head`` goes first (a contract row's
    ``k, t``)."""
    values = (theta_m, q_m, alpha_m, r[0], r[1], x_c[0], x_c[1])
    return np.array((*head, *values) if _IN_ORDER else [*head, *(values[i] for i in _MODEL_ROW)])


def reference_row_without_model(theta_r: float = 0.0, alpha_r: float = 0.0) -> np.ndarray:
    """Row for controllers without a reference model: NaN model outputs, ``r``, zero ``x_c``."""
    nan = float("nan")
    return reference_row({"theta_m": nan, "q_m": nan, "alpha_m": nan, "theta_r": theta_r,
                          "alpha_r": alpha_r, "x_c_theta": 0.0, "x_c_alpha": 0.0})


@runtime_checkable
class Controller(Protocol):
    """A fixed-step controller core (numpy only).

    Per step ``k`` the loop calls ``step(k, y_meas, x_hat, l_hat, fa_hat)`` with the Table 3
    sensors of step k and the observer's estimates for step k, and gets the surface commands
    (rad, ``roa, ria, re``) and one row of ``gra_contract.topics.REFERENCE_FIELDS``
    (``theta_m, q_m, alpha_m, theta_r, alpha_r, x_c_theta, x_c_alpha``; NaN model outputs
    where a controller has no reference model, ``x_c`` those of the next step).  Controllers
    that do not use the observer ignore its arguments (``None`` is accepted).  ``x_c`` are the
    integral states the observer needs at the *next* call (zeros for controllers without
    integral action).
    """

    name: str
    uses_observer: bool

    @property
    def x_c(self) -> np.ndarray: ...

    def step(
        self,
        k: int,
        y_meas: np.ndarray,
        x_hat: np.ndarray | None = None,
        l_hat: np.ndarray | None = None,
        fa_hat: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]: ...

    def reset(self) -> None: ...


class StaticLaw:
    """Base of the controllers without integral action or memory (SOF, OL): they keep no
    integral states, so the observer's ``x_c`` is zero, and there is nothing to reset."""

    uses_observer = False

    @property
    def x_c(self) -> np.ndarray:
        return np.zeros(2)

    def reset(self) -> None:
        """A static law has no state."""
