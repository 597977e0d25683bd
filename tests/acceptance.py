"""The Section 5 claims as checks over runs, shared by the monolithic-loop and the graph tests.

A "run" is anything with ``arrays[key]`` and ``fields[key]`` per topic key (``plant/loads`` ...):
a :class:`gra_sil.loop.RunResult`, or a bag read back (:func:`bag_run`).  Peaks are increments
from the 1-g trim, which is what the plant's outputs already are.  Flight variables are judged on
the true (noise-free) outputs ``C x``, not the noisy sensors: the claims are about the aircraft,
not about the sensor noise floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gra_design.statespace import StateSpaceModel

DEG = math.pi / 180.0
GUST_END = 3.0  # s: the Table 2 gust starting at 1 s has passed and the loads have rung down


@dataclass
class BagRun:
    """A recorded bag in the shape of a monolithic run result."""

    arrays: dict[str, np.ndarray]
    fields: dict[str, tuple[str, ...]]


def bag_run(path: Path) -> BagRun:
    from gra_bag import read_bag
    from gra_contract.topics import TOPICS

    bag = read_bag(path)
    return BagRun(
        arrays={t.key: bag.arrays[t.name].data for t in TOPICS},
        fields={t.key: tuple(bag.arrays[t.name].fields) for t in TOPICS},
    )


def true_output(run, model: StateSpaceModel, name: str) -> np.ndarray:
    """Noise-free output ``name`` from the recorded true state (``C x``; no gust Dg term)."""
    x = run.arrays["plant/state"][:, 2:]
    return x @ model.C[model.output_index(name)]


def column(run, key: str, name: str) -> np.ndarray:
    return run.arrays[key][:, run.fields[key].index(name)]


def peak(values: np.ndarray) -> float:
    return float(np.max(np.abs(values)))


def rbm(run) -> np.ndarray:
    return column(run, "plant/loads", "rbm")


def rtm(run) -> np.ndarray:
    return column(run, "plant/loads", "rtm")


def oscillation_amplitude(t: np.ndarray, values: np.ndarray, after: float = GUST_END) -> float:
    """Half the peak-to-peak excursion after ``after`` s."""
    sel = values[t >= after]
    return float(sel.max() - sel.min()) / 2.0


def check_normal_load_cut(ftc, sof, ol) -> None:
    """5.1: FTC and SOF each cut the peak RBM by >= 10 % against OL, without raising peak RTM."""
    for name, r in (("ftc", ftc), ("sof", sof)):
        cut = 1.0 - peak(rbm(r)) / peak(rbm(ol))
        assert cut >= 0.10, f"{name}: peak RBM cut {cut:.1%} < 10 %"
        assert peak(rtm(r)) <= peak(rtm(ol)), f"{name}: peak RTM raised"


def check_within_limits(run) -> None:
    """FTC's surfaces stay inside saturation (30 deg) and rate (80 deg/s) limits."""
    d = run.arrays["actuators/deflection"]
    assert np.abs(d[:, 2:5]).max() < 30.0 * DEG
    assert np.abs(d[:, 5:8]).max() < 80.0 * DEG


def check_back_to_trim(run, model: StateSpaceModel, by: float = 8.0) -> None:
    """theta, q and alpha within 0.1 deg (0.1 deg/s) of trim from ``by`` s on."""
    t = column(run, "plant/loads", "t")
    late = t >= by
    for name in ("theta", "q", "alpha"):
        worst = peak(true_output(run, model, name)[late])
        assert worst < 0.1 * DEG, f"|{name}| {math.degrees(worst):.3f} deg after {by:g} s"


def check_not_higher(ftc, sof, what: str) -> None:
    """FTC's peak RBM no higher than SOF's."""
    a, b = peak(rbm(ftc)), peak(rbm(sof))
    assert a <= b, f"{what}: FTC {a / 1e3:.1f} kN*m > SOF {b / 1e3:.1f} kN*m"


def check_lip(ftc, sof, model: StateSpaceModel, locked: float) -> None:
    """5.3: over the last 2 s FTC holds |theta| < 0.1 deg, SOF keeps >= 3x that pitch offset,
    FTC's ria opposes the locked roa, and fa_hat_roa is within 10 % of the locked value."""
    t = column(ftc, "plant/loads", "t")
    last = t >= t[-1] - 2.0 + 1e-9
    th_ftc = peak(true_output(ftc, model, "theta")[last])
    th_sof = np.abs(np.mean(true_output(sof, model, "theta")[last]))
    assert th_ftc < 0.1 * DEG, f"FTC |theta| {math.degrees(th_ftc):.3f} deg over the last 2 s"
    assert th_sof >= 3.0 * th_ftc, (
        f"SOF pitch offset {math.degrees(th_sof):.3f} deg < 3 x FTC's {math.degrees(th_ftc):.3f}"
    )
    d = ftc.arrays["actuators/deflection"]
    assert np.mean(d[last, 2]) > 0 > np.mean(d[last, 3]), "FTC's ria does not oppose roa"
    fa_hat = column(ftc, "observer/faults", "fa_hat_roa")[last]
    assert abs(np.mean(fa_hat) - locked) <= 0.10 * locked, (
        f"fa_hat_roa {math.degrees(np.mean(fa_hat)):.2f} deg vs locked {math.degrees(locked):.2f}"
    )


def check_ofc_peak(ftc, sof) -> None:
    """5.4: FTC's peak RBM lower than SOF's."""
    a, b = peak(rbm(ftc)), peak(rbm(sof))
    assert a < b, f"OFC: FTC peak RBM {a / 1e3:.1f} >= SOF {b / 1e3:.1f} kN*m"


def check_ofc_oscillation(ftc, sof) -> None:
    """5.4: after the gust, FTC's RBM oscillation amplitude no larger than SOF's."""
    t = column(ftc, "plant/loads", "t")
    a, b = oscillation_amplitude(t, rbm(ftc)), oscillation_amplitude(t, rbm(sof))
    assert a <= b, f"OFC after {GUST_END:g} s: FTC RBM amplitude {a / 1e3:.1f} > SOF {b / 1e3:.1f}"


def check_midflight_estimate(ftc, locked: float, onset: float, within: float = 1.0) -> None:
    """Mid-flight: fa_hat_roa within 10 % of the lock within ``within`` s of the fault, and
    staying there."""
    t = column(ftc, "observer/faults", "t")
    fa = column(ftc, "observer/faults", "fa_hat_roa")
    after = t >= onset + within
    err = np.abs(fa[after] - locked)
    assert err.max() <= 0.10 * locked, (
        f"fa_hat_roa off by up to {math.degrees(err.max()):.2f} deg after t = {onset + within:g} s"
    )
