"""The Foxglove layout ``docs/foxglove/gra-sil.json``: up to date, wired to the contract, and
its user scripts compile (TypeScript, strict) and compute the right numbers on real rows.

The scripts run under node (``tests/foxglove_client/run_script.mjs``, with the ``typescript``
package of that folder, installed by ``make setup``) on messages shaped as a viewer decodes
them from the bag's CDR: ``layout.dim[0].label`` and ``data``.
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from gra_contract.topics import DEFLECTION, FAULT_TRUTH, LOADS, OBSERVER_FAULTS, SENSORS, TOPICS
from gra_foxglove.server import REFERENCE_LOADS, RUN_TYPES

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "docs" / "foxglove" / "gra-sil.json"
RUNNER = ROOT / "tests" / "foxglove_client" / "run_script.mjs"


def _maker():
    spec = importlib.util.spec_from_file_location("make_layout",
                                                  LAYOUT.parent / "make_layout.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MAKER = _maker()
DOC = json.loads(LAYOUT.read_text())


def _run_all(jobs: list[tuple[str, list[dict]]]) -> list[dict]:
    node = shutil.which("node")
    if node is None or not (RUNNER.parent / "node_modules" / "typescript").is_dir():
        pytest.fail("node and tests/foxglove_client/node_modules are needed: run `make setup`")
    done = subprocess.run([node, str(RUNNER)], input=json.dumps(
        [{"source": src, "events": events} for src, events in jobs]),
        capture_output=True, text=True, timeout=120, check=True)
    return json.loads(done.stdout)


def _row(topic, values: dict[str, float]) -> dict:
    names = topic.columns()
    return {"topic": topic.name, "message": {"layout": {"dim": [{"label": ",".join(names)}]},
                                             "data": [values.get(n, 0.0) for n in names]}}


def _diag(node: str, values: dict[str, str]) -> dict:
    return {"topic": "/diagnostics", "message": {"status": [
        {"name": f"gra/{node}", "values": [{"key": k, "value": v} for k, v in values.items()]}]}}


def _events() -> dict[str, list[dict]]:
    """The rows each script is run on (in order)."""
    return {
        "loads": [_row(LOADS, {"rbm": 5.0e5, "rtm": -4.2e4})],
        "reference_loads": [_row(LOADS, {"rbm": 6.0e5, "rtm": 5.0e4})],
        "manoeuvre": [_row(SENSORS, {"theta": 0.01, "q": -0.02, "alpha": 0.03})],
        "surfaces": [_row(DEFLECTION, {"roa": 0.1, "ria_rate": -1.0})],
        "faults": [_row(FAULT_TRUTH, {"roa_l": 1.0, "roa_fa": math.radians(5.0), "ria_l": 0.5}),
                   _row(OBSERVER_FAULTS, {"l_hat_roa": 0.9, "fa_hat_roa": math.radians(4.8)})],
        "health": [_diag("plant", {"overruns": "3", "latency_p99_ms": "2.25", "step": "10"}),
                   _diag("controller", {"overruns": "1"})],
    }


@pytest.fixture(scope="module")
def scripts() -> dict[str, dict]:
    """Every script compiled and run once (one node process)."""
    events = _events()
    names = sorted(MAKER.SCRIPTS)
    out = _run_all([(MAKER.script_source(n), events.get(n, [])) for n in names])
    return dict(zip(names, out, strict=True))


def test_the_file_is_what_the_maker_writes():
    assert MAKER.OL_LOADS == REFERENCE_LOADS
    assert LAYOUT.read_text() == MAKER.render(), "run python docs/foxglove/make_layout.py"


def _leaves(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return _leaves(tree["first"]) + _leaves(tree["second"])


def test_every_panel_is_placed_and_every_plot_reads_a_script_output_field():
    assert sorted(_leaves(DOC["layout"])) == sorted(k for k in DOC["configById"]
                                                    if not k.startswith("NodePlayground"))
    outputs = {}
    for node in DOC["userNodes"].values():
        src = node["sourceCode"]
        topic = re.search(r'export const output = "([^"]+)"', src).group(1)
        fields = re.search(r"type Output = \{([^}]*)\}", src).group(1)
        outputs[topic] = set(re.findall(r"(\w+): number", fields))
    for panel, config in DOC["configById"].items():
        for series in config.get("paths", ()):
            topic, _, field = series["value"].rpartition(".")
            assert field in outputs.get(topic, ()), (panel, series["value"])


def test_script_inputs_and_column_names_are_the_contracts():
    columns = {t.name: set(t.columns()) for t in TOPICS if t.fields is not None}
    columns[MAKER.OL_LOADS] = set(LOADS.columns())
    for name, (inputs, _, body) in MAKER.SCRIPTS.items():
        for topic in inputs:
            assert topic in RUN_TYPES or topic == MAKER.OL_LOADS, (name, topic)
        wanted = set(re.findall(r'col\(m(?:essage)?, "(\w+)"\)', body))
        rows = [columns[t] for t in inputs if t in columns]
        if rows:
            assert wanted <= set().union(*rows), (name, wanted - set().union(*rows))


@pytest.mark.parametrize("name", sorted(MAKER.SCRIPTS))
def test_each_script_compiles_strict(scripts, name):
    assert scripts[name]["diagnostics"] == []
    assert scripts[name]["inputs"] == MAKER.SCRIPTS[name][0]
    assert scripts[name]["output"] == f"/studio_script/gra/{name}"


def test_scripts_compute_the_papers_units_on_contract_rows(scripts):
    deg = 180 / math.pi
    assert scripts["loads"]["results"] == [{"rbm_kNm": 500.0, "rtm_kNm": -42.0}]
    assert scripts["reference_loads"]["results"] == [{"rbm_kNm": 600.0, "rtm_kNm": 50.0}]
    assert scripts["manoeuvre"]["results"][0] == pytest.approx(
        {"theta_deg": 0.01 * deg, "q_deg_s": -0.02 * deg, "alpha_deg": 0.03 * deg})
    surf = scripts["surfaces"]["results"][0]
    assert surf["roa_deg"] == pytest.approx(0.1 * deg)
    assert surf["ria_rate_deg_s"] == pytest.approx(-deg)
    assert (surf["max_deg"], surf["min_deg"], surf["max_rate_deg_s"],
            surf["min_rate_deg_s"]) == (30, -30, 80, -80)
    faults = scripts["faults"]["results"]
    assert faults[0] is None
    assert faults[1]["l_roa"] == 1.0 and faults[1]["l_ria"] == 0.5
    assert faults[1]["fa_roa_deg"] == pytest.approx(5.0)
    assert faults[1]["fa_hat_roa_deg"] == pytest.approx(4.8)


def test_the_health_script_reads_diagnostics_of_every_node(scripts):
    out = scripts["health"]["results"]
    assert out[0]["plant_overruns"] == 3 and out[0]["latency_p99_ms"] == 2.25
    assert out[0]["controller_overruns"] is None  # NaN goes through JSON as null
    assert out[1]["controller_overruns"] == 1 and out[1]["plant_overruns"] == 3
