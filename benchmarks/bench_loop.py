"""Monolithic-loop speed and set-up time, against plain numpy/scipy loops run in the same process.

What is measured (LIP case, 200 Hz, ``--duration`` simulated seconds, best of ``--repeat``):

* steps/s of ``gra_sil.loop.run`` (the four runtimes of the graph, the contract rows, every
  topic recorded) for FTC, SOF and OL, and FTC once more with the fault diagnosis switched off
  (``observer.diagnosis.enabled: false``): the diagnosis's share of a step;
* the p50 time of one step of the four runtimes together (FTC), stepped as ``run`` steps them;
* the set-up time of ``build_runtimes`` in a fresh interpreter, with an empty design cache
  (every design computed) and again with the cache that run filled.

Baselines, and why these:

* **closed loop in bare numpy** -- the same plant (exact ZOH matrices), the same gust, sensor
  noise drawn in one block beforehand, and the SOF's static gain ``u = clip(K y)`` applied
  straight to the surfaces: what a user would write to simulate this closed loop in a script.
  It has no observer, no adaptive law, no actuator dynamics or faults and no per-topic rows, so
  it is a lower bound on the cost of any closed loop of this model in Python; the ratio says
  what everything else the bench computes costs on top of it.
* **``scipy.signal.dlsim``** for the open loop: the library routine a user would pick to
  simulate the discretised model with the surfaces at trim (it cannot close a loop, so it is
  the baseline of OL only).
* the **cold** set-up is the baseline of the warm one: what the cache saves.

Usage: ``python benchmarks/bench_loop.py [--duration 10] [--repeat 3]``.  Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from table import emit  # noqa: E402

CASE = "lip"
HERE = Path(__file__).resolve().parent


def _scenario(duration: float):
    from gra_contract.scenario import load_scenario

    return load_scenario(CASE).with_overrides(duration=duration)


def without_diagnosis(sc):
    """The scenario with the observer's fault diagnosis switched off."""
    observer = dict(sc.observer)
    return sc.with_overrides(observer={**observer, "diagnosis": {
        **dict(observer.get("diagnosis") or {}), "enabled": False}})


def loop_speed(sc, models, controller: str, repeat: int) -> float:
    """Best steps/s of ``gra_sil.loop.run`` (its stepping time, designs excluded)."""
    from gra_sil.loop import run

    return max(sc.n_steps / run(sc, controller, models).wall_time for _ in range(repeat))


def runtimes_p50(sc, models, repeat: int = 1) -> float:
    """p50 (s) of one FTC step of the four runtimes together, stepped as ``run`` does (the
    observer's diagnosis row to the controller at the next step), the best of ``repeat``
    runs."""
    from gra_sil.loop import build_runtimes, schedule_faults

    best = math.inf
    for _ in range(repeat):
        plant, faults, observer, ctrl = build_runtimes(sc, "ftc", models)
        schedule_faults(faults, sc)
        times = np.empty(sc.n_steps)
        command = reference = diagnosis = None
        clock = time.perf_counter
        for k in range(sc.n_steps):
            start = clock()
            sensors = plant.output_rows()[0]
            state, estimates = observer.on_inputs(sensors, command, reference)
            command, reference = ctrl.on_estimates(sensors, state, estimates, diagnosis)
            diagnosis = observer.diagnose()
            deflection, _ = faults.on_command(command)
            plant.advance(deflection)
            times[k] = clock() - start
        best = min(best, float(np.median(times)))
    return best


def bare_closed_loop(sc, models, repeat: int) -> float:
    """Best steps/s of the bare-numpy closed loop (module docstring)."""
    from gra_controller.runtime import make_controller
    from gra_design.design_model import design_model_for
    from gra_plant.gust import make_gust

    plant = models[1]
    disc = plant.discretise(sc.dt)
    sof = make_controller(sc, design_model_for(sc, models[0]), "sof").designed
    K, index, u_max = sof.K, sof.index, sof.params.u_max
    gust = make_gust(sc.gust, V=plant.airspeed, dt=sc.dt)
    w = np.array([gust.at(k, k * sc.dt)[0] for k in range(sc.n_steps)])
    noise = np.asarray(sc.noise_std) * np.random.default_rng(sc.seed).standard_normal(
        (sc.n_steps, 10))
    Ad, Bd, bgd, C, dg = disc.Ad, disc.Bd, disc.Bgd[:, 0], disc.C, disc.Dg[:, 0]
    best = 0.0
    for _ in range(repeat):
        x = np.zeros(plant.n_states)
        ys = np.empty((sc.n_steps, C.shape[0]))
        start = time.perf_counter()
        for k in range(sc.n_steps):
            y = C @ x + dg * w[k]
            ys[k] = y
            u = np.clip(K @ (y[:10] + noise[k])[index], -u_max, u_max)
            x = Ad @ x + Bd @ u + bgd * w[k]
        best = max(best, sc.n_steps / (time.perf_counter() - start))
    return best


def dlsim_open_loop(sc, models, repeat: int) -> float:
    """Best steps/s of ``scipy.signal.dlsim`` on the open-loop plant driven by the gust."""
    from scipy.signal import dlsim

    from gra_plant.gust import make_gust

    plant = models[1]
    disc = plant.discretise(sc.dt)
    gust = make_gust(sc.gust, V=plant.airspeed, dt=sc.dt)
    u = np.zeros((sc.n_steps, 4))
    u[:, 3] = [gust.at(k, k * sc.dt)[0] for k in range(sc.n_steps)]
    system = (disc.Ad, np.hstack([disc.Bd, disc.Bgd]), disc.C,
              np.hstack([np.zeros((disc.C.shape[0], 3)), disc.Dg]), sc.dt)
    best = 0.0
    for _ in range(repeat):
        start = time.perf_counter()
        dlsim(system, u)
        best = max(best, sc.n_steps / (time.perf_counter() - start))
    return best


def setup_child(controller: str) -> None:
    """In a fresh interpreter: the import, model and ``build_runtimes`` times, as JSON."""
    t0 = time.perf_counter()
    from gra_plant.runtime import plant_models
    from gra_sil.loop import build_runtimes

    t1 = time.perf_counter()
    sc = _scenario(1.0)
    models = plant_models(sc)
    t2 = time.perf_counter()
    build_runtimes(sc, controller, models)
    t3 = time.perf_counter()
    print(json.dumps({"imports": t1 - t0, "models": t2 - t1, "build": t3 - t2}))


def setup_times(controller: str, cache_dir: str) -> dict[str, float]:
    env = {**os.environ, "GRA_SIL_CACHE": cache_dir}
    out = subprocess.run([sys.executable, __file__, "--setup-child", controller], env=env,
                         capture_output=True, text=True, check=True, cwd=HERE.parent).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--setup-child", choices=("ftc", "sof", "ol"), help=argparse.SUPPRESS)
    args, _ = ap.parse_known_args()
    if args.setup_child:
        setup_child(args.setup_child)
        return 0
    from gra_plant.runtime import plant_models

    sc = _scenario(args.duration)
    models = plant_models(sc)
    bare = bare_closed_loop(sc, models, args.repeat)
    open_loop = dlsim_open_loop(sc, models, args.repeat)
    print(f"{CASE}, {sc.rate:g} Hz, {sc.n_steps} steps, best of {args.repeat}")
    print(f"bare numpy closed loop (SOF gain)  : {bare:8.0f} steps/s")
    print(f"scipy.signal.dlsim, open loop      : {open_loop:8.0f} steps/s")
    ftc = 0.0
    for controller in ("ftc", "sof", "ol"):
        speed = loop_speed(sc, models, controller, args.repeat)
        base, name = (open_loop, "scipy.signal.dlsim, open loop") if controller == "ol" else (
            bare, "bare numpy closed loop (SOF gain)")
        print(f"monolithic loop, {controller.upper():3s}               : {speed:8.0f} steps/s")
        emit("monolithic loop", f"{controller.upper()} steps/s", speed, "steps/s", name, base)
        if controller == "ftc":
            ftc = speed
    off = loop_speed(without_diagnosis(sc), models, "ftc", args.repeat)
    print(f"monolithic loop, FTC, no diagnosis : {off:8.0f} steps/s")
    emit("monolithic loop", "FTC steps/s, fault diagnosis off", off, "steps/s",
         "FTC with the diagnosis (the default), same run", ftc)
    p50 = runtimes_p50(sc, models, args.repeat)
    print(f"four runtimes, FTC, p50 per step   : {p50 * 1e6:8.1f} us")
    emit("monolithic loop", "four runtimes, FTC, p50 per step", p50 * 1e6, "us",
         "bare numpy closed loop, per step", 1e6 / bare, higher_is_better=False)
    for controller in ("ftc", "sof"):
        with tempfile.TemporaryDirectory(prefix="gra-sil-bench-cache-") as cache_dir:
            cold = setup_times(controller, cache_dir)
            warm = setup_times(controller, cache_dir)
        print(f"build_runtimes, {controller.upper()}: cold {cold['build']:.3f} s, warm "
              f"{warm['build']:.3f} s (fresh interpreter; imports {warm['imports']:.2f} s and "
              f"aircraft model {warm['models']:.2f} s before it)")
        emit("design cache", f"{controller.upper()} set-up (build_runtimes), warm cache",
             warm["build"], "s", "the same, cold cache (designs computed)", cold["build"],
             higher_is_better=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
