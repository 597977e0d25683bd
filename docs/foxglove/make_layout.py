"""Write ``docs/foxglove/gra-sil.json``, the Foxglove/Lichtblick layout of a gra-sil run.

The layout's plots read small user scripts (Foxglove "User Scripts", kept in the layout), which
look every column up by its name in the row's layout label (``layout.dim[0].label``, e.g.
``k,t,rbm,rtm``), turn SI into the units of the paper's figures (kN·m, degrees, deg/s) and add
the actuator limits as constant series.  Scripts run in the viewer on whatever it is fed, so
the one layout serves a live run (``--foxglove``), ``gra-sil play --foxglove`` and an opened
``.mcap`` bag alike.  ``tests/test_foxglove_layout.py`` checks that the file is this script's
output and that every topic and field it names is in the contract.

Usage: ``python docs/foxglove/make_layout.py`` (rewrites the JSON next to it).
"""

from __future__ import annotations

import json
from pathlib import Path

OUT = Path(__file__).resolve().parent / "gra-sil.json"
#: The healthy servo's stops and rate limit (gra_design.actuator defaults, the paper's
#: Section 5), drawn on the surface plots.
MAX_DEFLECTION_DEG = 30.0
MAX_RATE_DEG_S = 80.0
#: The loads of a reference run, served beside the run's with ``--foxglove-reference BAG``
#: (gra_foxglove.server.REFERENCE_LOADS): the open-loop run for the paper's "against OL".
OL_LOADS = "/gra/reference/plant/loads"

_HELPERS = """
// Column `name` of a contract row (std_msgs/Float64MultiArray, labels "k,t,..."), NaN if absent.
function col(msg: any, name: string): number {
  const names: string[] = String(msg.layout.dim[0].label).split(",");
  const i = names.indexOf(name);
  return i < 0 ? NaN : Number(msg.data[i]);
}
const DEG = 180 / Math.PI;
"""

#: name -> (inputs, output type body, function body); the output topic is /studio_script/gra/NAME.
SCRIPTS: dict[str, tuple[list[str], str, str]] = {
    "loads": (
        ["/gra/plant/loads"],
        "rbm_kNm: number; rtm_kNm: number;",
        """  const m = event.message;
  return { rbm_kNm: col(m, "rbm") / 1e3, rtm_kNm: col(m, "rtm") / 1e3 };""",
    ),
    # Its own script: a data source without the reference must not stop the run's curves.
    "reference_loads": (
        [OL_LOADS],
        "rbm_kNm: number; rtm_kNm: number;",
        """  const m = event.message;
  return { rbm_kNm: col(m, "rbm") / 1e3, rtm_kNm: col(m, "rtm") / 1e3 };""",
    ),
    "manoeuvre": (
        ["/gra/plant/sensors"],
        "theta_deg: number; q_deg_s: number; alpha_deg: number;",
        """  const m = event.message;
  return { theta_deg: col(m, "theta") * DEG, q_deg_s: col(m, "q") * DEG,
           alpha_deg: col(m, "alpha") * DEG };""",
    ),
    "surfaces": (
        ["/gra/actuators/deflection"],
        "roa_deg: number; ria_deg: number; re_deg: number; roa_rate_deg_s: number; "
        "ria_rate_deg_s: number; re_rate_deg_s: number; max_deg: number; min_deg: number; "
        "max_rate_deg_s: number; min_rate_deg_s: number;",
        """  const m = event.message;
  return {
    roa_deg: col(m, "roa") * DEG, ria_deg: col(m, "ria") * DEG, re_deg: col(m, "re") * DEG,
    roa_rate_deg_s: col(m, "roa_rate") * DEG, ria_rate_deg_s: col(m, "ria_rate") * DEG,
    re_rate_deg_s: col(m, "re_rate") * DEG,
    max_deg: %(d)s, min_deg: -%(d)s, max_rate_deg_s: %(r)s, min_rate_deg_s: -%(r)s,
  };""" % {"d": MAX_DEFLECTION_DEG, "r": MAX_RATE_DEG_S},  # noqa: UP031 - TS braces
    ),
    "faults": (
        ["/gra/observer/faults", "/gra/faults/truth"],
        "l_hat_roa: number; l_roa: number; l_hat_ria: number; l_ria: number; "
        "l_hat_re: number; l_re: number; fa_hat_roa_deg: number; fa_roa_deg: number; "
        "fa_hat_ria_deg: number; fa_ria_deg: number; fa_hat_re_deg: number; fa_re_deg: number;",
        """  const m = event.message;
  if (event.topic === "/gra/faults/truth") {
    for (const s of ["roa", "ria", "re"]) {
      truth["l_" + s] = col(m, s + "_l");
      truth["fa_" + s] = col(m, s + "_fa") * DEG;
    }
    return undefined;
  }
  return {
    l_hat_roa: col(m, "l_hat_roa"), l_roa: truth["l_roa"] ?? NaN,
    l_hat_ria: col(m, "l_hat_ria"), l_ria: truth["l_ria"] ?? NaN,
    l_hat_re: col(m, "l_hat_re"), l_re: truth["l_re"] ?? NaN,
    fa_hat_roa_deg: col(m, "fa_hat_roa") * DEG, fa_roa_deg: truth["fa_roa"] ?? NaN,
    fa_hat_ria_deg: col(m, "fa_hat_ria") * DEG, fa_ria_deg: truth["fa_ria"] ?? NaN,
    fa_hat_re_deg: col(m, "fa_hat_re") * DEG, fa_re_deg: truth["fa_re"] ?? NaN,
  };""",
    ),
    "health": (
        ["/diagnostics"],
        "plant_overruns: number; faults_overruns: number; observer_overruns: number; "
        "controller_overruns: number; latency_p50_ms: number; latency_p99_ms: number; "
        "latency_max_ms: number;",
        """  for (const status of event.message.status) {
    const node = String(status.name).replace("gra/", "");
    for (const kv of status.values) {
      if (kv.key === "overruns") { health[node + "_overruns"] = Number(kv.value); }
      if (node === "plant" && kv.key.startsWith("latency_")) { health[kv.key] = Number(kv.value); }
    }
  }
  return {
    plant_overruns: health["plant_overruns"] ?? NaN,
    faults_overruns: health["faults_overruns"] ?? NaN,
    observer_overruns: health["observer_overruns"] ?? NaN,
    controller_overruns: health["controller_overruns"] ?? NaN,
    latency_p50_ms: health["latency_p50_ms"] ?? NaN,
    latency_p99_ms: health["latency_p99_ms"] ?? NaN,
    latency_max_ms: health["latency_max_ms"] ?? NaN,
  };""",
    ),
}
#: Module-level state some scripts keep between events.
_STATE = {
    "faults": "const truth: Record<string, number> = {};\n",
    "health": "const health: Record<string, number> = {};\n",
}


def script_source(name: str) -> str:
    """The TypeScript of one user script."""
    inputs, fields, body = SCRIPTS[name]
    return (f"// gra-sil: {name} (written by docs/foxglove/make_layout.py)\n"
            f"export const inputs = {json.dumps(inputs)};\n"
            f'export const output = "/studio_script/gra/{name}";\n'
            f"{_HELPERS}{_STATE.get(name, '')}"
            f"type Output = {{ {fields} }};\n\n"
            "export default function script(event: { topic: string; message: any }): "
            "Output | undefined {\n"
            f"{body}\n}}\n")


def _series(path: str, label: str, color: str | None = None) -> dict:
    out = {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label}
    if color is not None:
        out["color"] = color
    return out


def _plot(title: str, series: list[dict], y_min: float | None = None,
          y_max: float | None = None) -> dict:
    return {"foxglovePanelTitle": title, "paths": series, "minYValue": y_min,
            "maxYValue": y_max, "showXAxisLabels": True, "showYAxisLabels": True,
            "showLegend": True, "legendDisplay": "top", "showPlotValuesInLegend": True,
            "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}


def panels() -> dict[str, dict]:
    """Every panel's configuration, by panel id."""
    s = "/studio_script/gra"
    limit = "#888888"
    return {
        "Plot!loads": _plot("Wing-root loads against open loop (kN·m)", [
            _series(f"{s}/loads.rbm_kNm", "RBM"), _series(f"{s}/loads.rtm_kNm", "RTM"),
            _series(f"{s}/reference_loads.rbm_kNm", "RBM, reference (OL)"),
            _series(f"{s}/reference_loads.rtm_kNm", "RTM, reference (OL)")]),
        "Plot!manoeuvre": _plot("Manoeuvre: θ, α (deg), q (deg/s)", [
            _series(f"{s}/manoeuvre.theta_deg", "θ (deg)"),
            _series(f"{s}/manoeuvre.q_deg_s", "q (deg/s)"),
            _series(f"{s}/manoeuvre.alpha_deg", "α (deg)")]),
        "Plot!deflection": _plot("Surface deflection (deg), stops ±30°", [
            _series(f"{s}/surfaces.roa_deg", "roa"), _series(f"{s}/surfaces.ria_deg", "ria"),
            _series(f"{s}/surfaces.re_deg", "re"),
            _series(f"{s}/surfaces.max_deg", "+30° stop", limit),
            _series(f"{s}/surfaces.min_deg", "−30° stop", limit)], -35.0, 35.0),
        "Plot!rate": _plot("Surface rate (deg/s), limit ±80°/s", [
            _series(f"{s}/surfaces.roa_rate_deg_s", "roa"),
            _series(f"{s}/surfaces.ria_rate_deg_s", "ria"),
            _series(f"{s}/surfaces.re_rate_deg_s", "re"),
            _series(f"{s}/surfaces.max_rate_deg_s", "+80°/s", limit),
            _series(f"{s}/surfaces.min_rate_deg_s", "−80°/s", limit)], -90.0, 90.0),
        "Plot!effectiveness": _plot("Fault estimates: effectiveness l̂ against truth l", [
            _series(f"{s}/faults.l_hat_{x}", f"l̂ {x}") for x in ("roa", "ria", "re")] + [
            _series(f"{s}/faults.l_{x}", f"l {x} (truth)") for x in ("roa", "ria", "re")],
            -0.1, 1.1),
        "Plot!offset": _plot("Fault estimates: offset f̂a against truth fa (deg)", [
            _series(f"{s}/faults.fa_hat_{x}_deg", f"f̂a {x}") for x in ("roa", "ria", "re")] + [
            _series(f"{s}/faults.fa_{x}_deg", f"fa {x} (truth)") for x in ("roa", "ria", "re")]),
        "Plot!health": _plot("Diagnostics: overruns (count) and chain latency (ms)", [
            _series(f"{s}/health.{n}_overruns", f"{n} overruns")
            for n in ("plant", "faults", "observer", "controller")] + [
            _series(f"{s}/health.latency_p99_ms", "latency p99 (ms)"),
            _series(f"{s}/health.latency_max_ms", "latency max (ms)")]),
        "DiagnosticSummary!health": {"foxglovePanelTitle": "Node diagnostics", "minLevel": 0,
                                     "pinnedIds": [], "hardwareIdFilter": "",
                                     "topicToRender": "/diagnostics", "sortByLevel": False},
        "NodePlayground!scripts": {"selectedNodeId": "gra-loads", "autoFormatOnSave": False},
    }


def _split(direction: str, first: object, second: object, percent: float = 50) -> dict:
    return {"direction": direction, "first": first, "second": second,
            "splitPercentage": percent}


def layout() -> dict:
    """The whole layout document."""
    tree = _split(
        "column",
        _split("row", "Plot!loads", "Plot!manoeuvre"),
        _split("column",
               _split("row", "Plot!deflection", "Plot!rate"),
               _split("row",
                      _split("row", "Plot!effectiveness", "Plot!offset"),
                      _split("column", "Plot!health", "DiagnosticSummary!health", 60),
                      66)),
        33)
    return {
        "configById": panels(),
        "globalVariables": {},
        "userNodes": {f"gra-{name}": {"name": f"gra {name}", "sourceCode": script_source(name)}
                      for name in SCRIPTS},
        "playbackConfig": {"speed": 1},
        "layout": tree,
    }


def render() -> str:
    return json.dumps(layout(), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    OUT.write_text(render())
    print(f"wrote {OUT}")
