"""Observer node: adaptive unknown-input observer with fault estimation (Eqs. 7-13, 20-21).

Step k uses sensors_k, command_{k-1} and the integral states x_c the controller reported with
reference_{k-1}; publishes the state estimate and the fault estimates, then the diagnosis (kind,
size, confidence and detection time per surface), which the controller takes at step k + 1.
"""

from __future__ import annotations

import numpy as np

from gra_contract.topics import (
    COMMAND,
    OBSERVER_DIAGNOSIS,
    OBSERVER_FAULTS,
    OBSERVER_STATE,
    REFERENCE,
    SENSORS,
)
from gra_observer.runtime import ObserverRuntime
from gra_ros.node import GraNode, exit_now, run_node


class ObserverNode(GraNode):
    def __init__(self) -> None:
        super().__init__("observer", {SENSORS.key: 0, COMMAND.key: -1, REFERENCE.key: -1})
        nominal = self.run_models()[0]
        self.runtime = ObserverRuntime(self.scenario, nominal)
        self.state_fields = OBSERVER_STATE.columns(self.runtime.state_names)

    def on_step(self, step: int, rows: dict[str, np.ndarray]) -> None:
        state, faults = self.runtime.on_inputs(
            rows[SENSORS.key], rows.get(COMMAND.key), rows.get(REFERENCE.key)
        )
        self.publish(OBSERVER_STATE, state, self.state_fields)
        self.publish(OBSERVER_FAULTS, faults, OBSERVER_FAULTS.columns())
        # After the estimates: the controller takes this row at the next step, so the bank's
        # evaluation runs while the chain computes this one (ObserverRuntime).
        self.publish(OBSERVER_DIAGNOSIS, self.runtime.diagnose(), OBSERVER_DIAGNOSIS.columns())

    def status(self) -> dict[str, str]:
        return self.runtime.status()


def main(argv: list[str] | None = None) -> int:
    return run_node(ObserverNode, argv)


if __name__ == "__main__":
    exit_now(main())
