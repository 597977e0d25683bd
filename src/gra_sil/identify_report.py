"""Summary of a fault-identification study (:mod:`gra_sil.identify`): confusion matrix,
false alarms, detection delays and estimation errors against the issue's targets."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from gra_contract.topics import SURFACES
from gra_sil.identify import FAULTY_KINDS

#: Targets: LOE |l_hat - l| <= 0.05; LIP |lock error| <= 0.25 deg and l_hat <= 0.05; OFC
#: amplitude within 10 % and frequency within 5 %.
LOE_TOL, LIP_TOL, LIP_L_MAX, AMP_TOL, FREQ_TOL = 0.05, math.radians(0.25), 0.05, 0.10, 0.05


def label(surface: str, kind: str) -> str:
    return "healthy" if kind == "none" or not surface else f"{surface}/{kind}"


def _errors(r: dict[str, Any]) -> dict[str, float]:
    """The case's estimation errors (only when the right kind is on the right surface)."""
    if r["declared_surface"] != r["surface"] or r["declared_kind"] != r["kind"]:
        return {}
    if r["kind"] == "loe":
        return {"l_err": abs(r["l_hat"] - r["value"])}
    if r["kind"] == "lip":
        return {"lock_err_deg": math.degrees(abs(r["lock_hat"] - r["value"])),
                "l_hat": r["l_hat"]}
    e = {"freq_err_rel": abs(r["frequency_hat"] - r["frequency"]) / r["frequency"]}
    # the fault's own amplitude (-1: the rate limit hides it); studies from before it was
    # reported have the surface's only
    own = r.get("amplitude_fault_hat", r["amplitude_hat"])
    if own >= 0.0:
        e["amp_err_rel"] = abs(own - r["amplitude"]) / r["amplitude"]
    real = r.get("amplitude_realised", 0.0)
    if real > 0.0:
        e["amp_err_rel_realised"] = abs(r["amplitude_hat"] - real) / real
    return e


def _meets(r: dict[str, Any], e: dict[str, float]) -> bool:
    if not e:
        return False
    if r["kind"] == "loe":
        return e["l_err"] <= LOE_TOL
    if r["kind"] == "lip":
        return e["lock_err_deg"] <= math.degrees(LIP_TOL) and e["l_hat"] <= LIP_L_MAX
    return e.get("amp_err_rel", math.inf) <= AMP_TOL and e["freq_err_rel"] <= FREQ_TOL


def _meets_realised(r: dict[str, Any], e: dict[str, float]) -> bool:
    """A rate-limited OFC (its surface at the rate limit, :func:`gra_sil.identify.
    evaluate_case`) against the amplitude its surface really made: the commanded one no
    longer shapes the motion, so that it is not identifiable from it."""
    return (bool(e) and r.get("rate_limited", False) and e["freq_err_rel"] <= FREQ_TOL
            and e.get("amp_err_rel_realised", math.inf) <= AMP_TOL)


def summarise(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Counts and statistics of a study (JSON-ready)."""
    confusion: Counter[tuple[str, str]] = Counter()
    delays, groups = [], {}
    false_alarms = mistakes = wrong_surfaces = wrong_kinds = 0
    for r in results:
        truth = label(r["surface"], r["kind"])
        pred = label(r["declared_surface"], r["declared_kind"])
        confusion[truth, pred] += 1
        if r["kind"] == "none":
            false_alarms += bool(r["ever_declared"])
            continue
        wrong = set(r["ever_declared"]) - {r["surface"]}
        wrong_kind = set(r["kinds_after_onset"]) - {r["kind"], "undetermined"}
        mistakes += bool(wrong or wrong_kind)
        wrong_surfaces += bool(wrong)
        wrong_kinds += bool(wrong_kind)
        if r["declared_surface"] == r["surface"] and r["t_detect"] >= 0:
            delays.append(r["t_detect"] - r["onset"])
        e = _errors(r)
        g = groups.setdefault((r["kind"], r["surface"]),
                              {"n": 0, "met": 0, "errors": [], "rl": 0, "rl_met": 0,
                               "hidden": 0})
        g["n"] += 1
        g["met"] += _meets(r, e)
        g["rl"] += bool(r.get("rate_limited", False))
        g["rl_met"] += _meets_realised(r, e)
        g["hidden"] += bool(e) and r["kind"].startswith("ofc") and "amp_err_rel" not in e
        g["errors"].append(e)
    table = []
    for (kind, surface), g in sorted(groups.items()):
        row = {"kind": kind, "surface": surface, "n": g["n"], "met": g["met"],
               "identified": sum(bool(e) for e in g["errors"]), "rate_limited": g["rl"],
               "rate_limited_met_realised": g["rl_met"], "amplitude_hidden": g["hidden"]}
        for key in sorted({k for e in g["errors"] for k in e}):
            vals = [e[key] for e in g["errors"] if key in e]
            row[key] = {"median": float(np.median(vals)), "worst": float(np.max(vals))}
        table.append(row)
    n_healthy = sum(r["kind"] == "none" for r in results)
    return {
        "cases": len(results), "healthy_cases": n_healthy, "false_alarms": false_alarms,
        "faulty_cases_with_a_wrong_surface_or_kind_ever": mistakes,
        "faulty_cases_with_a_wrong_surface_ever": wrong_surfaces,
        "faulty_cases_with_a_wrong_kind_ever": wrong_kinds,
        "confusion": {f"{a} -> {b}": n for (a, b), n in sorted(confusion.items())},
        "delay_s": ({"median": float(np.median(delays)), "worst": float(np.max(delays)),
                     "n": len(delays)} if delays else {}),
        "table": table,
    }


def markdown(summary: dict[str, Any], probe_deg: float) -> str:
    """The summary as Markdown: the accuracy table and the confusion matrix."""
    lines = [f"Fault identification study: {summary['cases']} cases, probing amplitude "
             f"{probe_deg:g} deg; false alarms {summary['false_alarms']} of "
             f"{summary['healthy_cases']} healthy runs; faulty runs with a wrong surface or "
             "kind declared at any time: "
             f"{summary['faulty_cases_with_a_wrong_surface_or_kind_ever']} (a wrong surface: "
             f"{summary['faulty_cases_with_a_wrong_surface_ever']}; a wrong kind on "
             "the right surface, shown at any time after the onset: "
             f"{summary['faulty_cases_with_a_wrong_kind_ever']}).",
             ""]
    d = summary["delay_s"]
    if d:
        lines += [f"Detection delay (onset to declaration, {d['n']} detected): median "
                  f"{d['median']:.2f} s, worst {d['worst']:.2f} s.", ""]
    lines += ["| kind | surface | n | right kind | meets target | rate-limited (of which "
              "within target against the realised amplitude) | own amplitude hidden by the "
              "rate limit | errors (median / worst) |",
              "|---|---|---|---|---|---|---|---|"]
    for row in summary["table"]:
        errs = "; ".join(f"{k} {v['median']:.3g} / {v['worst']:.3g}" for k, v in row.items()
                         if isinstance(v, dict))
        ofc = row["kind"].startswith("ofc")
        limited = f"{row['rate_limited']} ({row['rate_limited_met_realised']})" if ofc else ""
        hidden = str(row.get("amplitude_hidden", 0)) if ofc else ""
        lines.append(f"| {row['kind']} | {row['surface']} | {row['n']} | {row['identified']} | "
                     f"{row['met']} | {limited} | {hidden} | {errs} |")
    labels = ["healthy"] + [f"{s}/{k}" for k in FAULTY_KINDS for s in SURFACES]
    preds = sorted({k.split(" -> ")[1] for k in summary["confusion"]},
                   key=lambda x: (labels.index(x) if x in labels else 99, x))
    lines += ["", "Confusion matrix (rows: truth, columns: diagnosis at onset + 2 s):", "",
              "| truth | " + " | ".join(preds) + " |", "|---|" + "---|" * len(preds)]
    for a in labels:
        counts = [summary["confusion"].get(f"{a} -> {b}", 0) for b in preds]
        if any(counts):
            lines.append(f"| {a} | " + " | ".join(str(c) if c else "." for c in counts) + " |")
    return "\n".join(lines) + "\n"


def run_command(n_faulty: int, n_healthy: int, seed: int, probe: float, out: str,
                quiet: bool = False) -> int:
    """``gra-sil identify``: draw, run, summarise; writes ``<out>/identify.json`` and
    ``<out>/identify.md`` and prints the Markdown."""
    import json
    import sys
    from pathlib import Path

    from gra_sil.identify import draw_cases, run_study

    cases = draw_cases(n_faulty, n_healthy, seed)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    stem = "identify" if probe <= 0.0 else "identify-probe"
    partial = folder / f"{stem}.partial.jsonl"
    partial.write_text("")

    def progress(n: int, total: int, r: dict[str, Any]) -> None:
        with partial.open("a") as fh:  # a long study leaves its cases so far on disk
            fh.write(json.dumps(r) + "\n")
        if not quiet:
            print(f"\r{n}/{total} {label(r['surface'], r['kind'])} -> "
                  f"{label(r['declared_surface'], r['declared_kind'])}        ",
                  end="", file=sys.stderr, flush=True)

    results = run_study(cases, probe=probe, progress=progress)
    if not quiet:
        print(file=sys.stderr)
    summary = summarise(results)
    (folder / f"{stem}.json").write_text(json.dumps(
        {"seed": seed, "probe_rad": probe, "summary": summary, "cases": results}, indent=1))
    text = markdown(summary, math.degrees(probe))
    (folder / f"{stem}.md").write_text(text)
    print(text)
    return 0
