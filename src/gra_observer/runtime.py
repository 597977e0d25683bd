"""The observer node's per-step behaviour, shared by the node and the monolithic loop."""

from __future__ import annotations

import math

import numpy as np

from gra_contract.lockstep import check_step
from gra_contract.scenario import Scenario
from gra_contract.topics import COMMAND, DIAGNOSIS_FIELDS, REFERENCE, SENSORS, SURFACES
from gra_design.design_model import DesignModel, design_model_for, sensor_std
from gra_design.statespace import StateSpaceModel

_XC = [REFERENCE.columns().index(f) for f in ("x_c_theta", "x_c_alpha")]
# Adjacent in the contract, so a slice (a view, no gather) reads them; else the index list.
_XC_SLICE: slice | list[int] = slice(_XC[0], _XC[1] + 1) if _XC[1] == _XC[0] + 1 else _XC


class ObserverRuntime:
    """Adaptive UIO (Eqs. 7-13) with fault estimation (Eqs. 20-21), stepped by rows.

    Step k takes sensors_k, and command_{k-1} and reference_{k-1} (for the integral states
    x_c the controller integrates); both are ``None`` at step 0.  Besides the state and fault
    estimates it identifies the faults (:mod:`gra_observer.diagnosis`; the scenario's
    ``observer.diagnosis`` section sets it up): :meth:`diagnose` after :meth:`on_inputs`
    gives the step's diagnosis row.

    The diagnosis is a step of its own because its consumer, the FTC's OFC counter, takes the
    row of step k - 1 at step k (a fault-identification decision applied at the next control
    update): the node publishes the estimates first, and the bank's evaluations (a few ms,
    every few steps) run while the controller computes the step, off the chain's deadline.
    A caller that never calls :meth:`diagnose` still has the diagnoser stepped, at the next
    :meth:`on_inputs`, so the estimates do not depend on it.
    """

    def __init__(self, scenario: Scenario, nominal: StateSpaceModel,
                 design_model: DesignModel | None = None) -> None:
        from gra_observer.diagnosis import Diagnoser, DiagnosisParams
        from gra_observer.uio import AdaptiveUIO, ObserverParams

        self.scenario = scenario
        self.dm = design_model if design_model is not None else design_model_for(
            scenario, nominal)
        section = dict(scenario.observer)
        diag_params = DiagnosisParams.from_mapping(section.pop("diagnosis", None))
        params = ObserverParams.from_mapping({**section, "sensor_std": sensor_std(scenario)})
        self.core = AdaptiveUIO.design(self.dm, scenario.dt, params)
        self.diagnoser = Diagnoser(self.core.designed, diag_params)
        self.diag_row = np.empty(2 + len(DIAGNOSIS_FIELDS))
        self.state_names: tuple[str, ...] = tuple(self.dm.state_names)
        self.k = 0
        self._x_c0 = np.zeros(len(_XC))
        self._last_l = [1.0] * len(SURFACES)
        self._last_fa = [0.0] * len(SURFACES)
        #: (step, t) of the step :meth:`on_inputs` took whose diagnosis is not taken yet.
        self._undiagnosed: tuple[int, float] | None = None
        self._known: list[float] | None = None

    def on_inputs(self, sensors_row: np.ndarray, command_prev: np.ndarray | None,
                  reference_prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """State-estimate and fault-estimate rows for the current step (Eqs. 7-13, 20-21)."""
        if self._undiagnosed is not None:
            self.diagnose()
        k = self.k
        if sensors_row[0] != k:
            check_step(SENSORS, sensors_row, k)
        if k == 0:
            u_prev, x_c = None, self._x_c0
        else:
            if command_prev[0] != k - 1 or reference_prev[0] != k - 1:
                check_step(COMMAND, command_prev, k - 1)
                check_step(REFERENCE, reference_prev, k - 1)
            u_prev = command_prev[2 : 2 + len(SURFACES)]
            x_c = reference_prev[_XC_SLICE]
        core = self.core
        t = float(sensors_row[1])
        t_prev = t - self.scenario.dt
        known = core.known_d = self.diagnoser.predicted(t_prev) if k > 0 else None
        # x_hat goes straight into its row.
        state = np.empty(2 + core.x_hat.size)
        state[0], state[1] = k, t
        core.advance(sensors_row[2:], x_c, u_prev, out=state[2:])
        l_hat, fa_hat = core.estimates()
        self._last_l, self._last_fa = l_hat, fa_hat
        self._known = known
        self._undiagnosed = (k, t)
        self.k += 1
        return state, np.array([k, t, *l_hat, *fa_hat])

    def diagnose(self) -> np.ndarray:
        """Step the diagnoser with the step :meth:`on_inputs` took last (its ``d_hat`` and
        ``u_h``, unchanged until the next step) and return that step's diagnosis row: the
        runtime's own buffer, overwritten by the next :meth:`diagnose`.  Once per step; a
        second call returns the same row."""
        if self._undiagnosed is not None:
            k, t = self._undiagnosed
            self._undiagnosed = None
            if k > 0:
                core = self.core
                self.diagnoser.step(t - self.scenario.dt, core._d_hat, core._u_h, self._known)
            diag = self.diag_row
            diag[0], diag[1] = k, t
            diag[2:] = self.diagnoser.row()
        return self.diag_row

    def diagnosis_row(self) -> np.ndarray:
        """The ``/gra/observer/diagnosis`` row of the last step (a copy; :meth:`diagnose`)."""
        return self.diagnose().copy()

    def status(self) -> dict[str, str]:
        """Estimator status for /diagnostics: the current fault estimates and diagnosis."""
        out = {f"l_hat_{s}": f"{v:.4f}" for s, v in zip(SURFACES, self._last_l, strict=True)}
        out.update({f"fa_hat_{s}_deg": f"{math.degrees(v):.4f}"
                    for s, v in zip(SURFACES, self._last_fa, strict=True)})
        d = self.diagnoser
        out["diagnosis"] = ("healthy" if d.surface is None
                            else f"{SURFACES[d.surface]} kind {d.kind} at {d.t_detect:.3f} s")
        return out
