"""The actuator/fault node's per-step behaviour, shared by the node and the monolithic loop."""

from __future__ import annotations

import numpy as np

from gra_contract.lockstep import check_step
from gra_contract.scenario import FaultEvent, Scenario
from gra_contract.topics import COMMAND, SURFACES


class FaultRuntime:
    """Three surface actuators with injectable faults, stepped by command rows."""

    def __init__(self, scenario: Scenario) -> None:
        from gra_design.actuator import ActuatorParams
        from gra_faults.bank import ActuatorBank

        self.scenario = scenario
        self.params = ActuatorParams.from_mapping(scenario.actuator)
        self.bank = ActuatorBank(self.params, scenario.dt)
        self.k = 0

    def inject(self, event: FaultEvent) -> float:
        """Schedule a fault (or a clear, ``kind='none'``); returns the effective time.

        Raises
        ------
        gra_faults.faults.FaultError
            If the request is invalid; nothing is changed then.
        """
        from gra_faults.faults import FaultSpec

        spec = FaultSpec(
            surface=event.surface, kind=event.kind, value=event.value,
            amplitude=event.amplitude, frequency=event.frequency, start_time=event.start_time,
        )
        return self.bank.schedule(spec, now=self.now)

    @property
    def now(self) -> float:
        """Simulated time of the next step to be applied."""
        return self.k * self.scenario.dt

    def describe(self) -> tuple[list[dict], list[dict]]:
        """(active, pending) faults, one dict per surface / request, for the status service."""
        return self.bank.describe()

    def on_command(self, command_row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply actuator dynamics and faults over the step; return (deflection, truth) rows."""
        k = self.k
        if command_row[0] != k:
            check_step(COMMAND, command_row, k)
        values = command_row.tolist()
        t = float(values[1])
        self.bank.advance(k, t, values[2 : 2 + len(SURFACES)])
        deflection, rate, truth = self.bank.last_step()
        self.k += 1
        return np.array([k, t, *deflection, *rate]), np.array([k, t, *truth])
