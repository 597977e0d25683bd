"""A container process for the plant, fault, observer and controller nodes (``--compose``).

Each node stays the rclpy node it is in its own process, with its own parameters, topics and
``/diagnostics``; they share one participant and one events executor, and Fast DDS hands their
samples to one another inside the process instead of through shared memory.  That is what the
lockstep chain spends most of its time on across processes: waking the next process four times
a step (README, "Speed").  The recorder and the bringup stay separate processes, so a container
that dies still leaves a bag the recorder closes.

Parameters are those of the nodes: global ones (``-p scenario:=...``) reach all four, one meant
for one node is prefixed by its name (``-p gra_controller:mode:=sof``), as for any ROS process
that holds several nodes.
"""

from __future__ import annotations

from gra_controller.node import ControllerNode
from gra_faults.node import FaultNode
from gra_observer.node import ObserverNode
from gra_plant.node import PlantNode
from gra_ros.node import exit_now, run_nodes

#: The nodes a container holds, in the order they are built: consumers first, the time master
#: last (as the bringup starts separate processes).
NODE_CLASSES = (FaultNode, ObserverNode, ControllerNode, PlantNode)


def main(argv: list[str] | None = None) -> int:
    return run_nodes(NODE_CLASSES, argv)


if __name__ == "__main__":
    exit_now(main())
