"""The shared signal contract: topic names, vector layouts and fault-kind codes.

Every vector exchanged between nodes (and every row of the monolithic loop's output) starts
with ``[k, t]``: the step index and the simulated time in seconds.  The field names that follow
are defined here once; the ROS nodes put them into ``layout.dim[0].label`` so a bag explains
itself, and the monolithic loop stores them under ``<key>:fields`` in its ``.npz``.

All values are SI: radians, rad/s, metres, m/s, m/s^2, newton-metres.  ``n_z`` is in g.
"""

from __future__ import annotations

from dataclasses import dataclass

NAMESPACE = "/gra"
HEADER: tuple[str, ...] = ("k", "t")
SURFACES: tuple[str, ...] = ("roa", "ria", "re")

#: Codes of the fault kinds of Table 1 as carried in ``/gra/faults/truth``.
FAULT_KINDS: dict[str, int] = {"none": 0, "lip": 1, "loe": 2, "ofc_liquid": 3, "ofc_solid": 4}
#: The kinds a fault request may ask for ("none" is the healthy state, reached by a clear).
INJECTABLE_KINDS: tuple[str, ...] = tuple(k for k in FAULT_KINDS if k != "none")

SENSOR_FIELDS: tuple[str, ...] = (
    "z", "theta", "q", "alpha", "a_z", "n_z", "z_wing", "theta_wing", "a_z_wing", "alpha_nose",
)
LOAD_FIELDS: tuple[str, ...] = ("rbm", "rtm")
GUST_FIELDS: tuple[str, ...] = ("w_g", "w_g_dot")
DEFLECTION_FIELDS: tuple[str, ...] = SURFACES + tuple(f"{s}_rate" for s in SURFACES)
FAULT_TRUTH_FIELDS: tuple[str, ...] = tuple(
    f"{s}_{q}" for s in SURFACES for q in ("kind", "l", "fa")
)
FAULT_ESTIMATE_FIELDS: tuple[str, ...] = tuple(f"l_hat_{s}" for s in SURFACES) + tuple(
    f"fa_hat_{s}" for s in SURFACES
)
#: Per surface: the identified kind (a ``FAULT_KINDS`` code, or -1 for a fault detected whose
#: kind is not yet identified), its confidence (0-1), the effectiveness l, the lock position
#: (rad), the OFC's amplitude (rad), frequency (Hz) and phase (rad, of ``A sin(2 pi f t +
#: phase)``) as the surface moves (the fundamental of its motion), the time the fault was
#: detected (s, -1 before), and the OFC's own amplitude (rad, the ``A`` of Table 1: above
#: ``amplitude`` when the rate limit clips the motion; -1 while it is not known, or when the
#: clipped motion cannot tell it); ``gra_observer.diagnosis``.
DIAGNOSIS_PER_SURFACE: tuple[str, ...] = (
    "kind", "confidence", "l", "lock", "amplitude", "frequency", "phase", "t_detect",
    "amplitude_fault",
)
DIAGNOSIS_FIELDS: tuple[str, ...] = tuple(
    f"{s}_{q}" for s in SURFACES for q in DIAGNOSIS_PER_SURFACE
)
#: The diagnosis kind code of a fault detected whose kind is not (yet) identified.
KIND_UNDETERMINED = -1
COMMAND_FIELDS: tuple[str, ...] = SURFACES
#: Reference-model outputs, the command r, and the integral states x_c of Eq. 4 for the NEXT step
#: (the observer's augmented state x_p = [x; x_c] needs them; the controller owns them).
REFERENCE_FIELDS: tuple[str, ...] = (
    "theta_m", "q_m", "alpha_m", "theta_r", "alpha_r", "x_c_theta", "x_c_alpha",
)


@dataclass(frozen=True)
class Topic:
    """One topic of the contract: its ROS name and the fields after ``[k, t]``.

    ``fields`` is ``None`` for the two topics whose layout depends on the model (the true and
    the estimated state); their names come from the model's ``state_names``.
    """

    name: str
    fields: tuple[str, ...] | None

    @property
    def key(self) -> str:
        """The name without the namespace, e.g. ``plant/loads`` (the ``.npz`` key)."""
        return self.name[len(NAMESPACE) + 1 :]

    def columns(self, state_names: tuple[str, ...] | None = None) -> tuple[str, ...]:
        """Full column names including the ``k, t`` header."""
        fields = self.fields if self.fields is not None else state_names
        if fields is None:
            raise ValueError(f"topic {self.name} needs the model's state names for its layout")
        return HEADER + tuple(fields)


SENSORS = Topic(f"{NAMESPACE}/plant/sensors", SENSOR_FIELDS)
LOADS = Topic(f"{NAMESPACE}/plant/loads", LOAD_FIELDS)
STATE = Topic(f"{NAMESPACE}/plant/state", None)
GUST = Topic(f"{NAMESPACE}/plant/gust", GUST_FIELDS)
DEFLECTION = Topic(f"{NAMESPACE}/actuators/deflection", DEFLECTION_FIELDS)
FAULT_TRUTH = Topic(f"{NAMESPACE}/faults/truth", FAULT_TRUTH_FIELDS)
OBSERVER_STATE = Topic(f"{NAMESPACE}/observer/state", None)
OBSERVER_FAULTS = Topic(f"{NAMESPACE}/observer/faults", FAULT_ESTIMATE_FIELDS)
OBSERVER_DIAGNOSIS = Topic(f"{NAMESPACE}/observer/diagnosis", DIAGNOSIS_FIELDS)
COMMAND = Topic(f"{NAMESPACE}/controller/command", COMMAND_FIELDS)
REFERENCE = Topic(f"{NAMESPACE}/controller/reference", REFERENCE_FIELDS)

TOPICS: tuple[Topic, ...] = (
    SENSORS, LOADS, STATE, GUST, DEFLECTION, FAULT_TRUTH, OBSERVER_STATE, OBSERVER_FAULTS,
    COMMAND, REFERENCE, OBSERVER_DIAGNOSIS,
)

#: The four nodes of the graph, each its own process.
NODES: tuple[str, ...] = ("plant", "faults", "observer", "controller")
#: Who publishes each data topic, and which nodes consume it (the recorder takes every topic).
PUBLISHER: dict[Topic, str] = {
    SENSORS: "plant", LOADS: "plant", STATE: "plant", GUST: "plant",
    DEFLECTION: "faults", FAULT_TRUTH: "faults",
    OBSERVER_STATE: "observer", OBSERVER_FAULTS: "observer", OBSERVER_DIAGNOSIS: "observer",
    COMMAND: "controller", REFERENCE: "controller",
}
CONSUMERS: dict[Topic, tuple[str, ...]] = {
    SENSORS: ("observer", "controller"), DEFLECTION: ("plant",), COMMAND: ("faults", "observer"),
    REFERENCE: ("observer",), OBSERVER_STATE: ("controller",), OBSERVER_FAULTS: ("controller",),
    OBSERVER_DIAGNOSIS: ("controller",),
}

CLOCK_TOPIC = "/clock"
DIAGNOSTICS_TOPIC = "/diagnostics"
READY_TOPIC = f"{NAMESPACE}/ready"
#: Latched topic on which the bringup tells the recorder why the run ended (``std_msgs/String``
#: holding a JSON object of strings: ``reason``, ``node``, ``detail``); on it the recorder
#: writes the ``gra_sil.end`` record and closes the bag.
END_TOPIC = f"{NAMESPACE}/run_end"
#: The reasons a run ends, as recorded: ``finished`` (every node completed), ``interrupted``
#: (SIGINT, Ctrl-C) and ``terminated`` (SIGTERM) to the bringup, ``node-killed`` (a node ended
#: by a signal), ``node-failed`` (a node exited with an error), ``node-hung`` (a node silent for
#: the bringup's hang limit), ``disk-full``, ``bringup-died`` (the recorder lost its bringup)
#: and ``error`` (anything else the bringup refuses to go on with: a timeout, a refused fault).
END_REASONS: tuple[str, ...] = (
    "finished", "interrupted", "terminated", "node-killed", "node-failed", "node-hung",
    "disk-full", "bringup-died", "error",
)
FAULT_EVENTS_TOPIC = f"{NAMESPACE}/faults/events"
INJECT_SERVICE = f"{NAMESPACE}/faults/inject"
STATUS_SERVICE = f"{NAMESPACE}/faults/status"


def published_by(node: str) -> tuple[Topic, ...]:
    """Data topics a node publishes."""
    return tuple(t for t, n in PUBLISHER.items() if n == node)


def consumed_by(node: str) -> tuple[Topic, ...]:
    """Data topics a node subscribes to."""
    return tuple(t for t, ns in CONSUMERS.items() if node in ns)
