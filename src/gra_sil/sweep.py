"""CS-25.341(a) tuned-gust sweep: peak wing-root loads against gust gradient H per controller.

For each gust gradient H the Table 2 flight condition meets the CS-25 '1-cosine' gust of that
gradient (U_ds = U_ref F_g (H/107)^(1/6), at 8000 m), and each controller flies it in the
monolithic loop (the same arithmetic as the graph, without the process overhead, since a sweep
is many short runs).  The result is the load envelope: peak |RBM| and |RTM| per H and
controller, and the worst case.  The sweep is a preset of a campaign (:func:`sweep_spec`, run
by :mod:`gra_sil.campaign` on Dask): the peaks are the campaign's ``rbm_peak`` and ``rtm_peak``,
the increments from the trimmed start, which for a gust starting at t = 1 s are the loads
themselves.

F_g comes from public E190-class masses (MTOW 51.8 t, MLW 44.0 t, MZFW 40.9 t, Z_mo 12 497 m):
0.81 at sea level, 0.93 at 8000 m, where it also explains the paper's w_g0 = 12.845 m/s at
H = L_g/2 with ISA density.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gra_contract.scenario import CONTROLLERS, Scenario, ScenarioError
from gra_plant.gust import H_MAX, H_MIN

#: Public E190-class masses (kg) and maximum operating altitude (m) for F_g.
CLASS_MASSES = {"mtow": 51800.0, "mlw": 44000.0, "mzfw": 40900.0, "zmo": 12497.0}


@dataclass
class SweepResult:
    gradients: np.ndarray                # H, m
    peaks: dict[str, dict[str, np.ndarray]]  # controller -> {'rbm', 'rtm'} -> per H (N*m)

    def worst(self, load: str = "rbm") -> tuple[str, float, float]:
        """(controller, H, peak) of the largest peak of ``load`` over the sweep."""
        best = max(((c, i) for c in self.peaks for i in range(len(self.gradients))),
                   key=lambda ci: self.peaks[ci[0]][load][ci[1]])
        c, i = best
        return c, float(self.gradients[i]), float(self.peaks[c][load][i])


def parse_range(text: str) -> np.ndarray:
    """``"9:107:10"`` -> 9, 19, ..., 99, 107 (the end is always included)."""
    from gra_sil.campaign.axes import inclusive_range

    try:
        parts = [float(p) for p in text.split(":")]
    except ValueError:
        raise ScenarioError(f"--H: expected START:STOP:STEP in metres, got {text!r}") from None
    if len(parts) == 1:
        values = np.array(parts)
    elif len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
        raise ScenarioError(f"--H: expected START:STOP:STEP with STEP > 0, got {text!r}")
    else:
        values = np.array(inclusive_range(*parts))
    outside = values[(values < H_MIN) | (values > H_MAX)]
    if outside.size:
        raise ScenarioError(f"--H: CS-25 gust gradients lie in [{H_MIN:g}, "
                            f"{H_MAX:g}] m, got {outside[0]:g} in {text!r}")
    return values


def gust_scenario(base: Scenario, H: float, t_start: float = 1.0) -> Scenario:
    """``base`` with its gust replaced by the CS-25 tuned gust of gradient ``H``."""
    return base.with_overrides(gust=sweep_gust(t_start) | {"H": float(H)},
                               name=f"{base.name}-H{H:g}")


def sweep_gust(t_start: float = 1.0) -> dict[str, Any]:
    """The sweep's gust without its gradient: CS-25 at 8000 m, F_g from :data:`CLASS_MASSES`."""
    return {"kind": "cs25", "altitude": 8000.0, "t_start": t_start, **CLASS_MASSES}


def sweep_spec(gradients: np.ndarray, controllers: tuple[str, ...] = CONTROLLERS,
               base: str = "normal", duration: float = 6.0) -> dict[str, Any]:
    """The campaign spec of a sweep (what ``bringup/campaigns/cs25-envelope.yaml`` holds for
    the default gradients): the base scenario's gust replaced by the CS-25 tuned gust, one
    case per gradient, each flown by every controller through the loop."""
    return {"name": "cs25-sweep", "base": str(base), "duration": float(duration),
            "controllers": list(controllers), "through": "loop", "gust": sweep_gust(),
            "axes": {"gust.H": [float(h) for h in gradients]}}


def sweep(gradients: np.ndarray, controllers: tuple[str, ...] = CONTROLLERS,
          base: str = "normal", duration: float = 6.0, *, out: Path | None = None,
          workers: int | None = None, scheduler: str | None = None,
          progress: bool = False) -> SweepResult:
    """Run every (H, controller) pair as a campaign (:mod:`gra_sil.campaign`); see the module
    docstring.  ``out``: keep the campaign's results and report there (default: a temporary
    folder); ``workers``, ``scheduler``: as ``gra-sil campaign``."""
    from gra_sil.campaign.engine import run_campaign
    from gra_sil.campaign.results import read_results
    from gra_sil.campaign.spec import parse_spec

    campaign = parse_spec(sweep_spec(gradients, controllers, base, duration))
    with tempfile.TemporaryDirectory(prefix="gra-sweep-") as tmp:
        folder = Path(out) if out is not None else Path(tmp)
        run_campaign(campaign, folder, workers=workers, scheduler=scheduler,
                     progress=progress, report=out is not None, resume=out is not None)
        _, rows = read_results(folder / "results.parquet")
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        raise ScenarioError(f"sweep: run {failed[0]['run']} ({failed[0]['controller']}, "
                            f"H = {failed[0]['gust.H']:g} m) failed: {failed[0]['error']}")
    by_run = {(float(r["gust.H"]), r["controller"]): r for r in rows}
    peaks = {c: {load: np.array([by_run[(float(H), c)][f"{load}_peak"] for H in gradients])
                 for load in ("rbm", "rtm")} for c in controllers}
    return SweepResult(np.asarray(gradients, dtype=float), peaks)


def plot_envelope(result: SweepResult, path: Path) -> Path:
    """Peak |RBM| and |RTM| against H for each controller, worst case marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, load, title in ((axes[0], "rbm", "wing-root bending moment"),
                            (axes[1], "rtm", "wing-root torsion moment")):
        for c, p in result.peaks.items():
            ax.plot(result.gradients, p[load] / 1e3, marker="o", ms=3, label=c.upper())
        c, H, v = result.worst(load)
        ax.plot([H], [v / 1e3], "k*", ms=12, label=f"worst: {c.upper()}, H = {H:g} m")
        ax.set_xlabel("gust gradient H (m)")
        ax.set_ylabel(f"peak |{load.upper()}| (kN·m)")
        ax.set_title(f"CS-25 tuned gusts, 8000 m: {title}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def format_table(result: SweepResult) -> str:
    cols = list(result.peaks)
    head = "H (m)  " + "  ".join(f"{c.upper():>5s} RBM {c.upper():>5s} RTM" for c in cols)
    lines = [head + "   (kN*m)"]
    for i, H in enumerate(result.gradients):
        row = "  ".join(
            f"{result.peaks[c]['rbm'][i] / 1e3:9.1f} {result.peaks[c]['rtm'][i] / 1e3:9.1f}"
            for c in cols
        )
        lines.append(f"{H:5.0f}  {row}")
    for load in ("rbm", "rtm"):
        c, H, v = result.worst(load)
        lines.append(f"worst {load.upper()}: {v / 1e3:.1f} kN*m with {c.upper()} at H = {H:g} m")
    return "\n".join(lines)
