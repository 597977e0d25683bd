"""Nodes of a run that the bringup does not start: ``gra-sil run --external NAMES``.

A flight-control computer or a second PC joins a bench by running some of the four nodes itself
(``gra-sil node NAME ...``, :mod:`gra_sil.nodecli`); the bringup then starts only the others.
Everything that goes over DDS still applies to an external node: the start barrier (the plant
waits for ready from every node, started here or not), the hang and stall watchdogs (they read
``/diagnostics``) and the final reports.  What does not: the bringup has no process of it to
watch, signal or stop.

The plant and the recorder always run with the bringup: the plant is the time master (it starts
every step, so the run's start and end are its), and the recorder writes the bag.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from gra_contract.topics import INJECT_SERVICE, NODES, READY_TOPIC
from gra_sil.endings import RunEnd

#: The nodes that may run outside the bringup.
EXTERNAL_NODES: tuple[str, ...] = tuple(n for n in NODES if n != "plant")
#: Why the others may not.
STAY_WITH_BRINGUP: dict[str, str] = {
    "plant": "it is the time master (it starts every step), so it runs with the bringup",
    "recorder": "it writes the bag, so it runs with the bringup",
}


def check_external(names: Sequence[str]) -> tuple[str, ...]:
    """The external nodes of ``--external``, checked.

    Raises
    ------
    ValueError
        One line naming the flag and the bad entry: an empty list or entry, an unknown node, one
        named twice, the plant or the recorder.
    """
    seen: list[str] = []
    for name in names:
        if not name:
            raise ValueError("--external: an empty name; give e.g. observer,controller")
        if name in STAY_WITH_BRINGUP:
            raise ValueError(f"--external: the {name} cannot be external: "
                             f"{STAY_WITH_BRINGUP[name]}")
        if name not in EXTERNAL_NODES:
            raise ValueError(f"--external: unknown node {name!r} (the nodes that may run "
                             f"outside the bringup: {', '.join(EXTERNAL_NODES)})")
        if name in seen:
            raise ValueError(f"--external: {name!r} is named twice")
        seen.append(name)
    return tuple(seen)


class ExternalNodes:
    """What the bringup knows of its external nodes: which have announced ready, and whether
    the fault node runs in the run's inject mode.

    Parameters
    ----------
    names : sequence of str
        The run's external nodes (checked by :func:`check_external`); may be empty.
    """

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        #: Every name announced on the ready topic so far (the bringup's own too).
        self.ready: set[str] = set()

    def watch(self, node: Any) -> None:
        """Have ``node`` (the bringup's) note the ready announcements, if any node is external."""
        if not self.names:
            return
        from std_msgs.msg import String

        from gra_ros.messages import LATCHED_READER_QOS

        node.create_subscription(String, READY_TOPIC, lambda msg: self.ready.add(msg.data),
                                 LATCHED_READER_QOS)

    def note(self, graph: Iterable[str]) -> str:
        """For a start that timed out: ``''`` without external nodes, else which of them never
        announced ready and whether each is on the graph at all (``graph``: node names)."""
        missing = [n for n in self.names if n not in self.ready]
        if not missing:
            return "; every external node announced ready" if self.names else ""
        present = set(graph)
        states = [f"{n} (on the graph, its topics not all matched)" if f"gra_{n}" in present
                  else f"{n} (not on the graph: is `gra-sil node {n}` running on this domain?)"
                  for n in missing]
        return (f"; waited for the external nodes {', '.join(self.names)}: never announced "
                f"ready: {', '.join(states)}")

    def check_mode(self, diagnostics: Mapping[str, Mapping[str, str]],
                   inject_service: bool) -> RunEnd | None:
        """The end of a run whose external fault node offers the inject service when the run
        has none (``--no-inject-service``): that node would not apply the scenario's faults."""
        offered = diagnostics.get("faults", {}).get("inject_service")
        if "faults" not in self.names or inject_service or offered != "true":
            return None
        return RunEnd("error", "faults", (
            f"offers {INJECT_SERVICE}, but the run was started with --no-inject-service, so it "
            "does not apply the scenario's faults itself: start it with `gra-sil node faults "
            "--no-inject-service ...`"))
