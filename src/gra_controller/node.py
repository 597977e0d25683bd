"""Controller node: FTC (Eqs. 15-25), SOF or open loop, selected by the ``mode`` parameter."""

from __future__ import annotations

import numpy as np

from gra_contract.scenario import CONTROLLERS
from gra_contract.topics import (
    COMMAND,
    OBSERVER_DIAGNOSIS,
    OBSERVER_FAULTS,
    OBSERVER_STATE,
    REFERENCE,
    SENSORS,
)
from gra_controller.runtime import ControllerRuntime
from gra_ros.node import GraNode, NodeSetupError, exit_now, param_descriptor, run_node


class ControllerNode(GraNode):
    def __init__(self) -> None:
        super().__init__(
            "controller", {SENSORS.key: 0, OBSERVER_STATE.key: 0, OBSERVER_FAULTS.key: 0,
                           OBSERVER_DIAGNOSIS.key: -1}
        )
        self.declare_parameter("mode", "ftc", param_descriptor("ftc | sof | ol"))
        mode = self.get_parameter("mode").value
        if mode not in CONTROLLERS:
            raise NodeSetupError(
                f"parameter mode: must be one of {list(CONTROLLERS)}, got {mode!r}"
            )
        nominal = self.run_models()[0]
        self.runtime = ControllerRuntime(self.scenario, nominal, mode)

    def on_step(self, step: int, rows: dict[str, np.ndarray]) -> None:
        command, reference = self.runtime.on_estimates(
            rows[SENSORS.key], rows[OBSERVER_STATE.key], rows[OBSERVER_FAULTS.key],
            rows.get(OBSERVER_DIAGNOSIS.key)
        )
        self.publish(COMMAND, command, COMMAND.columns())
        self.publish(REFERENCE, reference, REFERENCE.columns())

    def status(self) -> dict[str, str]:
        return self.runtime.status()


def main(argv: list[str] | None = None) -> int:
    return run_node(ControllerNode, argv)


if __name__ == "__main__":
    exit_now(main())
