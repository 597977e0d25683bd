"""One in-memory form for every recorded run, whether a ROS bag or a monolithic ``.npz``.

A :class:`Run` holds, per topic key of the contract (``plant/loads``, ``observer/faults`` ...),
the column names and the ``(rows, columns)`` array, plus what the analysis needs to know about
the run: scenario (as plain data), controller, step ``dt``, fault onsets, the nodes' final
health reports and, for a bag cut short, how much of it was recovered.

Two sources are understood:

* MCAP bags written by the recorder (read with :func:`gra_bag.read_bag`, which needs no
  ROS): the scenario comes from the ``gra_sil.scenario`` metadata record (JSON, see
  :mod:`gra_bag.runinfo`), the controller from ``gra_sil.run``, the model units from the
  ``plant_model.npz`` attachment, fault requests from ``/gra/faults/events`` and node health
  from ``/diagnostics``;
* ``.npz`` files of :meth:`gra_sil.loop.RunResult.save`: one array per topic key, its column
  names under ``<key>:fields``, the scenario as JSON and the controller name.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gra_bag import (
    MCAP_MAGIC,
    RUN_RECORD,
    SCENARIO_RECORD,
    BagError,
    is_mcap,
    read_bag,
    scenario_from_metadata,
)
from gra_bag.scanner import check_bag_file
from gra_contract.diagnostics import diagnostic_values
from gra_contract.topics import (
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    FAULT_EVENTS_TOPIC,
    FAULT_KINDS,
    FAULT_TRUTH,
    HEADER,
    NAMESPACE,
    SURFACES,
    TOPICS,
)

_ZIP_MAGIC = b"PK\x03\x04"
_KIND_NAMES: dict[int, str] = {code: name for name, code in FAULT_KINDS.items()}
#: Topics every analysis needs (loads, manoeuvre, surfaces); the others are optional.
REQUIRED_KEYS: tuple[str, ...] = ("plant/loads", "plant/sensors", "actuators/deflection")
_CONTRACT_FIELDS: dict[str, tuple[str, ...]] = {
    t.key: t.columns() for t in TOPICS if t.fields is not None
}


class RunError(ValueError):
    """A file cannot be analysed: not a bag or run file, no gra-sil topics, a missing topic."""


@dataclass(frozen=True)
class Signal:
    """All rows of one topic: ``data[:, j]`` is the column ``fields[j]``; ``k`` and ``t`` first."""

    key: str
    fields: tuple[str, ...]
    data: np.ndarray

    def __post_init__(self) -> None:
        if self.data.ndim != 2 or self.data.shape[1] != len(self.fields):
            raise RunError(
                f"topic {self.key}: data of shape {self.data.shape} do not match "
                f"{len(self.fields)} fields"
            )

    def column(self, name: str) -> np.ndarray:
        """One column by name (``'t'``, ``'rbm'``, ``'l_hat_roa'`` ...)."""
        try:
            return self.data[:, self.fields.index(name)]
        except ValueError:
            raise RunError(
                f"topic {self.key} has no field {name!r}; it has {', '.join(self.fields)}"
            ) from None

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    @property
    def k(self) -> np.ndarray:
        return self.column("k")

    def __len__(self) -> int:
        return int(self.data.shape[0])


@dataclass(frozen=True)
class FaultChange:
    """A surface's fault kind changes at time ``t`` (from ``/gra/faults/truth`` or events)."""

    surface: str
    kind: str
    t: float


@dataclass
class Run:
    """A recorded run, whichever file it came from (see the module docstring)."""

    path: Path
    source: str  # 'mcap' or 'npz'
    topics: dict[str, Signal]
    scenario: dict[str, Any]
    controller: str
    dt: float
    fault_changes: tuple[FaultChange, ...] = ()
    events: tuple[dict[str, Any], ...] = ()
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    state_units: dict[str, str] = field(default_factory=dict)
    truncated: bool = False
    recovered_messages: int | None = None
    expected_messages: int | None = None
    complete_steps: int | None = None
    expected_steps: int | None = None
    empty_topics: tuple[str, ...] = ()
    info: dict[str, str] = field(default_factory=dict)
    #: Per topic key, rows whose step ``k`` appeared before (two runs on one domain, a replayed
    #: stream): such a run is not complete even when every chunk was read.
    repeated_rows: dict[str, int] = field(default_factory=dict)

    # -- access --------------------------------------------------------------------------------
    @property
    def scenario_name(self) -> str:
        return str(self.scenario.get("name") or self.path.stem)

    @property
    def label(self) -> str:
        """Short name for tables and legends: the controller in capitals."""
        return self.controller.upper()

    def has(self, key: str) -> bool:
        return key in self.topics

    def topic(self, key: str) -> Signal:
        """The rows of topic ``key`` (without namespace, e.g. ``'plant/loads'``).

        Raises
        ------
        RunError
            Naming the run, the missing topic and the topics it has.
        """
        try:
            return self.topics[key]
        except KeyError:
            raise RunError(
                f"{self.path.name}: no topic {key!r} (it has {', '.join(sorted(self.topics))})"
            ) from None

    def column(self, key: str, name: str) -> np.ndarray:
        """One column of one topic, e.g. ``run.column('plant/loads', 'rbm')``."""
        return self.topic(key).column(name)

    # -- faults --------------------------------------------------------------------------------
    @property
    def fault_onsets(self) -> dict[str, float]:
        """Per faulted surface the first time a fault (any kind but ``none``) is active."""
        onsets: dict[str, float] = {}
        for change in self.fault_changes:
            if change.kind != "none" and change.surface not in onsets:
                onsets[change.surface] = change.t
        return onsets

    @property
    def fault_kinds(self) -> dict[str, str]:
        """Per faulted surface the first fault kind active on it."""
        kinds: dict[str, str] = {}
        for change in self.fault_changes:
            if change.kind != "none":
                kinds.setdefault(change.surface, change.kind)
        return kinds

    # -- scenario values -----------------------------------------------------------------------
    def scenario_value(self, dotted: str, default: Any = None) -> Any:
        """A scenario entry by dotted path (``'gust.t_start'``), or ``default``."""
        node: Any = self.scenario
        for part in dotted.split("."):
            if not isinstance(node, Mapping) or part not in node:
                return default
            node = node[part]
        return node

    @property
    def step_note(self) -> str:
        """One line on repeated steps: empty when every step appears once per topic."""
        if not self.repeated_rows:
            return ""
        key, extra = max(self.repeated_rows.items(), key=lambda item: item[1])
        rows = len(self.topics[key]) if key in self.topics else extra
        return (f"repeated steps: {extra:,} of {rows:,} rows of {key} repeat a step "
                f"({len(self.repeated_rows)} topic(s) affected); two runs on one ROS domain "
                f"mix their messages like this")

    @property
    def recovery_note(self) -> str:
        """One line on completeness (truncation, repeated steps): empty for a complete file."""
        notes = [n for n in (self._truncation_note(), self.step_note) if n]
        return "; ".join(notes)

    def _truncation_note(self) -> str:
        if not self.truncated:
            return ""
        bits = []
        if self.recovered_messages is not None:
            of = f" of {self.expected_messages:,}" if self.expected_messages else ""
            bits.append(f"recovered {self.recovered_messages:,}{of} messages")
        if self.complete_steps is not None and self.expected_steps:
            bits.append(
                f"{self.complete_steps:,} of {self.expected_steps:,} steps on every data topic"
            )
        return "truncated bag: " + ", ".join(bits) if bits else "truncated bag"


def unique_labels(runs: Sequence[Run]) -> list[str]:
    """Controller labels of runs, made unique with the file name when one appears twice."""
    plain = [r.label for r in runs]
    return [
        lab if plain.count(lab) == 1 else f"{lab} ({r.path.stem})"
        for lab, r in zip(plain, runs, strict=True)
    ]


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------


def load_run(path: str | Path, require: Sequence[str] = REQUIRED_KEYS) -> Run:
    """Load a bag (``.mcap``) or a monolithic run (``.npz``) into a :class:`Run`.

    The kind is told from the file's first bytes (MCAP magic or zip), not its name.

    Parameters
    ----------
    path : path
    require : sequence of str
        Topic keys that must be present with at least one row.

    Raises
    ------
    RunError
        If the file does not exist, is neither MCAP nor a gra-sil ``.npz``, holds no ``/gra``
        topic, or lacks a required topic.  The message is one line naming the file.
    """
    p = Path(path)
    try:
        check_bag_file(p, what="bag or run file")
    except BagError as exc:
        raise RunError(str(exc)) from None
    with open(p, "rb") as fh:
        head = fh.read(len(MCAP_MAGIC))
    if not head:
        raise RunError(f"{p} is empty (0 bytes): not an MCAP bag nor a gra-sil .npz run")
    if is_mcap(head):
        run = _load_mcap(p)
    elif head.startswith(_ZIP_MAGIC):
        run = _load_npz(p)
    else:
        raise RunError(
            f"{p}: not an MCAP bag nor a gra-sil .npz run (it starts with {head[:8]!r})"
        )
    run.repeated_rows = _repeated_rows(run.topics)
    missing = [key for key in require if key not in run.topics]
    if missing:
        empty = [k for k in missing if k in run.empty_topics]
        detail = f" ({', '.join(empty)} recorded without messages)" if empty else ""
        raise RunError(
            f"{p.name}: missing topic(s) {', '.join(missing)}{detail}; "
            f"it has {', '.join(sorted(run.topics)) or 'none'}"
        )
    return run


def _signal(key: str, fields: Sequence[str], data: np.ndarray) -> Signal:
    """A Signal, falling back to the contract's field names when a bag lost its labels."""
    names = tuple(str(f) for f in fields)
    expected = _CONTRACT_FIELDS.get(key)
    if names[: len(HEADER)] != HEADER and expected and len(expected) == data.shape[1]:
        names = expected
    return Signal(key, names, np.asarray(data, dtype=np.float64))


def _load_mcap(path: Path) -> Run:
    try:
        bag = read_bag(path)
        scenario = scenario_from_metadata(bag.metadata.get(SCENARIO_RECORD, {}))
    except BagError as exc:
        raise RunError(str(exc)) from None
    prefix = NAMESPACE + "/"
    topics: dict[str, Signal] = {}
    empty: list[str] = []
    for name, arr in bag.arrays.items():
        if not name.startswith(prefix):
            continue
        key = name[len(prefix) :]
        if arr.count == 0:
            empty.append(key)
            continue
        topics[key] = _signal(key, arr.fields, arr.data)
    if not topics:
        raise RunError(f"{path.name}: every /gra topic is empty ({', '.join(empty)})")
    run_meta = dict(bag.metadata.get(RUN_RECORD, {}))
    controller = run_meta.get("controller") or _guess_controller(path)
    events = tuple(_decode_events(bag))
    diagnostics = _final_diagnostics(bag)
    state_units = _state_units(bag)
    n_steps = _int_or_none(run_meta.get("n_steps"))
    stepped = [t for t in bag.counts if t.startswith(prefix) or t == CLOCK_TOPIC]
    stepped = [t for t in stepped if t != FAULT_EVENTS_TOPIC]
    complete = min((bag.counts[t] for t in stepped), default=0)
    if bag.truncated:
        expected = None
        if n_steps:
            unstepped = bag.message_count - sum(bag.counts[t] for t in stepped)
            expected = n_steps * len(stepped) + unstepped
    else:
        expected = bag.expected_count
    run = Run(
        path=path, source="mcap", topics=topics, scenario=scenario,
        controller=str(controller).lower(), dt=_dt(scenario, run_meta, topics),
        events=events, diagnostics=diagnostics, state_units=state_units,
        truncated=bag.truncated, recovered_messages=bag.message_count,
        expected_messages=expected, complete_steps=complete, expected_steps=n_steps,
        empty_topics=tuple(empty), info=run_meta,
    )
    run.fault_changes = _fault_changes(run)
    return run


def _load_npz(path: Path) -> Run:
    try:
        with np.load(path, allow_pickle=False) as z:
            contents = {name: z[name] for name in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise RunError(f"{path}: not a readable .npz file ({exc})") from None
    arrays = {name: (contents[f"{name}:fields"].tolist(), arr)
              for name, arr in contents.items()
              if not name.endswith(":fields") and f"{name}:fields" in contents}
    scenario: dict[str, Any] = {}
    if "scenario_json" in contents:
        try:
            scenario = json.loads(str(contents["scenario_json"]))
        except json.JSONDecodeError as exc:
            raise RunError(f"{path.name}: scenario_json is not valid JSON ({exc})") from None
    controller = str(contents["controller"]) if "controller" in contents else None
    return run_from_arrays(path, arrays, scenario, controller)


def run_from_arrays(path: Path, arrays: Mapping[str, tuple[Sequence[str], np.ndarray]],
                    scenario: Mapping[str, Any], controller: str | None) -> Run:
    """The :class:`Run` of a monolithic run's topics, as its ``.npz`` loads: for a loop
    result in memory (a campaign's run) as for the file.

    Parameters
    ----------
    path : path
        The run's file name (it need not exist; the controller is guessed from it if
        ``controller`` is ``None``).
    arrays : mapping
        Topic key -> (field names, rows); a topic without rows is noted as empty.
    scenario : mapping
        The scenario as recorded (``Scenario.to_dict``).
    controller : str or None

    Raises
    ------
    RunError
        If no topic has rows.
    """
    topics: dict[str, Signal] = {}
    empty: list[str] = []
    for name, (fields, arr) in arrays.items():
        data = np.asarray(arr, dtype=np.float64)
        if data.ndim != 2 or data.shape[0] == 0:
            empty.append(name)
            continue
        topics[name] = _signal(name, fields, data)
    if not topics:
        raise RunError(
            f"{path.name}: no gra-sil topics (a run .npz has '<key>' and '<key>:fields' arrays)"
        )
    run = Run(
        path=path, source="npz", topics=topics, scenario=dict(scenario),
        controller=(controller or _guess_controller(path)).lower(),
        dt=_dt(scenario, {}, topics), empty_topics=tuple(empty),
    )
    run.fault_changes = _fault_changes(run)
    return run


def _repeated_rows(topics: Mapping[str, Signal]) -> dict[str, int]:
    """Per stepped topic (one with a ``k`` column), the rows whose step came before."""
    out: dict[str, int] = {}
    for key, sig in topics.items():
        if "k" not in sig.fields or len(sig) < 2:
            continue
        extra = len(sig) - int(np.unique(sig.k).size)
        if extra:
            out[key] = extra
    return out


def _guess_controller(path: Path) -> str:
    """``normal-ftc.mcap`` -> ``ftc`` (the bringup's default bag name); else ``?``."""
    tail = path.stem.rsplit("-", 1)[-1].lower()
    return tail if tail in ("ftc", "sof", "ol") else "?"


def _int_or_none(text: str | None) -> int | None:
    try:
        return int(float(text)) if text is not None else None
    except ValueError:
        return None


def _dt(scenario: Mapping[str, Any], run_meta: Mapping[str, str], topics: Mapping[str, Signal]
        ) -> float:
    """Step of the run: the scenario's rate, else the median spacing of recorded times."""
    for rate in (run_meta.get("rate_hz"), scenario.get("rate")):
        try:
            value = float(rate)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            continue
        if math.isfinite(value) and value > 0:
            return 1.0 / value
    for sig in topics.values():
        if len(sig) > 1:
            step = float(np.median(np.diff(sig.t)))
            if step > 0:
                return step
    raise RunError("cannot tell the step of the run: no rate recorded and fewer than two rows")


def _decode_events(bag: Any) -> Iterable[dict[str, Any]]:
    raw = bag.raw.get(FAULT_EVENTS_TOPIC)
    if raw is None or raw.count == 0:
        return []
    keys = ("seq", "step", "sim_time", "surface", "kind", "value", "amplitude", "frequency",
            "start_time", "success", "message", "effective_time")
    out = []
    for msg in raw.decode():
        out.append({k: getattr(msg, k, None) for k in keys})
    return out


def _final_diagnostics(bag: Any) -> dict[str, dict[str, str]]:
    """Last status per diagnostic name, preferring one marked ``final``."""
    raw = bag.raw.get(DIAGNOSTICS_TOPIC)
    if raw is None or raw.count == 0:
        return {}
    last: dict[str, dict[str, str]] = {}
    for msg in raw.decode():
        for status in getattr(msg, "status", []):
            values = diagnostic_values(status)
            values["message"] = status.message
            previous = last.get(status.name)
            if previous is not None and previous.get("final") == "true" \
                    and values.get("final") != "true":
                continue
            last[status.name] = values
    return last


def _state_units(bag: Any) -> dict[str, str]:
    att = bag.attachments.get("plant_model.npz")
    if att is None:
        return {}
    try:
        with np.load(io.BytesIO(att.data), allow_pickle=False) as z:
            names = [str(s) for s in z["state_names"].tolist()]
            units = [str(s) for s in z["state_units"].tolist()] if "state_units" in z else []
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return {}
    return dict(zip(names, units, strict=False)) if len(units) == len(names) else {}


def _fault_changes(run: Run) -> tuple[FaultChange, ...]:
    """Fault kind changes per surface, from the truth topic's kind codes.

    Without the truth topic, accepted fault events give the same information (effective time).
    """
    if run.has(FAULT_TRUTH.key):
        truth = run.topic(FAULT_TRUTH.key)
        t = truth.t
        changes: list[FaultChange] = []
        for surface in SURFACES:
            try:
                codes = np.rint(truth.column(f"{surface}_kind")).astype(int)
            except RunError:
                continue
            prev = np.r_[FAULT_KINDS["none"], codes[:-1]]
            for i in np.flatnonzero(codes != prev):
                kind = _KIND_NAMES.get(int(codes[i]), f"code {int(codes[i])}")
                changes.append(FaultChange(surface, kind, float(t[i])))
        return tuple(sorted(changes, key=lambda c: (c.t, SURFACES.index(c.surface))))
    changes = [
        FaultChange(str(e["surface"]), str(e["kind"]), float(e["effective_time"]))
        for e in run.events
        if e.get("success") and e.get("surface") in SURFACES and e.get("effective_time") is not None
        and math.isfinite(float(e["effective_time"]))
    ]
    if not changes and not run.events:
        # Last resort: the scenario's own schedule (what was asked, not what was applied).
        for f in run.scenario.get("faults") or []:
            if isinstance(f, Mapping) and f.get("surface") in SURFACES:
                changes.append(FaultChange(
                    str(f["surface"]), str(f.get("kind", "none")), float(f.get("start_time", 0.0))
                ))
    return tuple(sorted(changes, key=lambda c: (c.t, SURFACES.index(c.surface))))
