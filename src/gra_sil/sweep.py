"""CS-25.341(a) tuned-gust sweep: peak wing-root loads against gust gradient H per controller.

For each gust gradient H the Table 2 flight condition meets the CS-25 '1-cosine' gust of that
gradient (U_ds = U_ref F_g (H/107)^(1/6), at 8000 m), and each controller flies it in the
monolithic loop (the same arithmetic as the graph, without the process overhead, since a sweep
is many short runs).  The result is the load envelope: peak |RBM| and |RTM| per H and
controller, and the worst case.

F_g comes from public E190-class masses (MTOW 51.8 t, MLW 44.0 t, MZFW 40.9 t, Z_mo 12 497 m):
0.81 at sea level, 0.93 at 8000 m, where it also explains the paper's w_g0 = 12.845 m/s at
H = L_g/2 with ISA density.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gra_contract.scenario import CONTROLLERS, Scenario, ScenarioError, load_scenario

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
    try:
        parts = [float(p) for p in text.split(":")]
    except ValueError:
        raise ScenarioError(f"--H: expected START:STOP:STEP in metres, got {text!r}") from None
    if len(parts) == 1:
        return np.array(parts)
    if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
        raise ScenarioError(f"--H: expected START:STOP:STEP with STEP > 0, got {text!r}")
    start, stop, step = parts
    values = list(np.arange(start, stop + 1e-9, step))
    if values[-1] < stop - 1e-9:
        values.append(stop)
    return np.array(values)


def gust_scenario(base: Scenario, H: float, t_start: float = 1.0) -> Scenario:
    """``base`` with its gust replaced by the CS-25 tuned gust of gradient ``H``."""
    gust = {"kind": "cs25", "H": float(H), "altitude": 8000.0, "t_start": t_start,
            **CLASS_MASSES}
    return base.with_overrides(gust=gust, name=f"{base.name}-H{H:g}")


def sweep(gradients: np.ndarray, controllers: tuple[str, ...] = CONTROLLERS,
          base: str = "normal", duration: float = 6.0) -> SweepResult:
    """Run every (H, controller) pair; see the module docstring."""
    from gra_plant.runtime import plant_models
    from gra_sil.loop import run

    sc0 = load_scenario(base).with_overrides(duration=duration)
    models = plant_models(sc0)
    peaks = {c: {"rbm": np.zeros(len(gradients)), "rtm": np.zeros(len(gradients))}
             for c in controllers}
    for i, H in enumerate(gradients):
        sc = gust_scenario(sc0, H)
        for c in controllers:
            r = run(sc, c, models=models)
            peaks[c]["rbm"][i] = np.abs(r.column("plant/loads", "rbm")).max()
            peaks[c]["rtm"][i] = np.abs(r.column("plant/loads", "rtm")).max()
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
