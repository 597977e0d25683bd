"""The gra-sil metadata records of a run bag: their names and how the scenario is stored.

MCAP metadata is a string-to-string map.  The recorder stores the scenario (its
``Scenario.to_dict()`` plain data) as one JSON text under :data:`SCENARIO_JSON_KEY` of the
:data:`SCENARIO_RECORD` record, so it comes back exactly, types and empty entries included, as
the ``.npz`` runs store it too.  The run's options go into :data:`RUN_RECORD` as strings.

Bags recorded before the JSON form hold a flattened map instead (``{'gust.w0': '12.845'}``,
values written with ``str``); :func:`scenario_from_metadata` still reads those, parsing each
value as a Python literal where it is one.  That form cannot tell ``'1'`` from ``1`` nor keep
an empty mapping, which is why it is no longer written.
"""

from __future__ import annotations

import ast
import json
from collections.abc import Mapping
from typing import Any

from gra_bag.errors import BagError

SCENARIO_RECORD = "gra_sil.scenario"
SCENARIO_JSON_KEY = "json"
RUN_RECORD = "gra_sil.run"
#: Why the run ended (reason, node, detail, simulated time reached), written when the bag closes.
END_RECORD = "gra_sil.end"


def scenario_metadata(scenario: Mapping[str, Any]) -> dict[str, str]:
    """The :data:`SCENARIO_RECORD` map of a scenario's plain data (``Scenario.to_dict()``).

    Raises
    ------
    BagError
        If the data are not JSON-serialisable.
    """
    try:
        return {SCENARIO_JSON_KEY: json.dumps(dict(scenario))}
    except (TypeError, ValueError) as exc:
        raise BagError(f"scenario data cannot be stored as JSON: {exc}") from None


def scenario_from_metadata(record: Mapping[str, str]) -> dict[str, Any]:
    """The scenario's plain data from a bag's :data:`SCENARIO_RECORD` map (``{}`` if empty).

    Raises
    ------
    BagError
        If the JSON text is not valid JSON or not an object.
    """
    if SCENARIO_JSON_KEY not in record:
        return _unflatten(record)
    text = record[SCENARIO_JSON_KEY]
    try:
        scenario = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BagError(f"metadata {SCENARIO_RECORD}: {SCENARIO_JSON_KEY} is not valid JSON "
                       f"({exc})") from None
    if not isinstance(scenario, dict):
        raise BagError(f"metadata {SCENARIO_RECORD}: {SCENARIO_JSON_KEY} holds a "
                       f"{type(scenario).__name__}, not an object: {text[:40]!r}")
    return scenario


def _literal(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return text


def _unflatten(flat: Mapping[str, str]) -> dict[str, Any]:
    """The old flattened form: ``{'gust.w0': '12.8'}`` -> ``{'gust': {'w0': 12.8}}``."""
    out: dict[str, Any] = {}
    for key, text in flat.items():
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            nxt = node.get(part)
            if not isinstance(nxt, dict):
                nxt = node[part] = {}
            node = nxt
        node[parts[-1]] = _literal(text)
    return out
