"""The per-step entry points on contract rows are the checked ones, bit for bit (issue 11).

Each runtime has a fast path (rows in, rows out, one finite check per step) beside the checked
entry point that names a bad value; these tests hold the two to the same numbers, and send bad
rows through the fast path to see them refused with the checked path's message.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gra_contract.lockstep import StepError, check_step
from gra_contract.scenario import load_scenario
from gra_contract.topics import SENSORS
from gra_controller.adaptive import ControllerError
from gra_design.actuator import ActuatorParams, follow_stepper, servo_stepper
from gra_observer.uio import ObserverError
from gra_sil.loop import build_runtimes, schedule_faults


@pytest.fixture(scope="module")
def lip():
    """The LIP case's runtimes stepped 400 steps by the loop's order, with every input kept."""
    sc = load_scenario("lip").with_overrides(duration=2.0)
    plant, faults, observer, ctrl = build_runtimes(sc, "ftc")
    schedule_faults(faults, sc)
    rows = []
    command = reference = diag = None
    for _ in range(sc.n_steps):
        sensors = plant.output_rows()[0]
        prev = (command, reference)
        state, est = observer.on_inputs(sensors, command, reference)
        command, reference = ctrl.on_estimates(sensors, state, est, diag)
        rows.append((sensors, prev, state, est, diag, command, reference))
        diag = observer.diagnosis_row()
        plant.advance(faults.on_command(command)[0])
    return sc, rows


def test_ftc_rows_path_is_the_checked_step_bit_for_bit(lip):
    sc, rows = lip
    from gra_controller.runtime import ControllerRuntime
    from gra_plant.runtime import plant_models

    twin = ControllerRuntime(sc, plant_models(sc)[0], "ftc").core
    for k, (sensors, _, state, est, diag, command, reference) in enumerate(rows):
        u, ref = twin.step(k, sensors[2:].copy(), state[2:].copy(), est[2:5].tolist(),
                           est[5:].tolist(), None if diag is None else diag[2:].copy())
        np.testing.assert_array_equal(command[2:], u)
        np.testing.assert_array_equal(reference[2:], ref)
        assert command[0] == reference[0] == k and command[1] == sensors[1]


def test_observer_rows_path_is_the_checked_step_bit_for_bit(lip):
    sc, rows = lip
    from gra_observer.runtime import ObserverRuntime
    from gra_plant.runtime import plant_models

    obs = ObserverRuntime(sc, plant_models(sc)[0])
    core = obs.core
    for k, (sensors, (command, reference), state, est, _, _, _) in enumerate(rows):
        core.known_d = obs.diagnoser.predicted(float(sensors[1]) - sc.dt) if k else None
        x_hat, l_hat, fa_hat = core.step(
            sensors[2:].tolist(), [0.0, 0.0] if k == 0 else reference[7:9].tolist(),
            None if k == 0 else command[2:5].tolist())
        if k:
            obs.diagnoser.step(float(sensors[1]) - sc.dt, core._d_hat, core._u_h, core.known_d)
        np.testing.assert_array_equal(state[2:], x_hat)
        np.testing.assert_array_equal(est[2:], np.concatenate([l_hat, fa_hat]))


def test_bad_rows_are_refused_with_the_checked_message(lip):
    sc, rows = lip
    from gra_controller.runtime import ControllerRuntime
    from gra_observer.runtime import ObserverRuntime
    from gra_plant.runtime import plant_models

    nominal = plant_models(sc)[0]
    sensors, _, state, est, diag, _, _ = rows[0]
    bad = sensors.copy()
    bad[5] = np.nan
    with pytest.raises(ControllerError, match="y_meas has a non-finite entry at index 3"):
        ControllerRuntime(sc, nominal, "ftc").on_estimates(bad, state, est, diag)
    bad = state.copy()
    bad[-1] = np.inf
    with pytest.raises(ControllerError, match="x_hat has a non-finite entry"):
        ControllerRuntime(sc, nominal, "ftc").on_estimates(sensors, bad, est, diag)
    with pytest.raises(ControllerError, match="x_hat must have"):
        ControllerRuntime(sc, nominal, "ftc").on_estimates(sensors, state[:-1], est, diag)
    with pytest.raises(ObserverError, match="y_meas"):
        ObserverRuntime(sc, nominal).on_inputs(np.concatenate([[0, 0.0], [np.nan] * 10]),
                                               None, None)
    obs = ObserverRuntime(sc, nominal)
    obs.on_inputs(rows[0][0], None, None)
    command, reference = rows[0][5], rows[0][6]
    bad = command.copy()
    bad[3] = -np.inf
    with pytest.raises(ObserverError, match="u_prev must be 3 finite values"):
        obs.on_inputs(rows[1][0], bad, reference)
    with pytest.raises(StepError, match="expected step 1, got 0"):
        obs.on_inputs(rows[0][0], command, reference)


def test_a_nan_step_is_refused():
    with pytest.raises(StepError, match="expected step 3, got nan"):
        check_step(SENSORS, np.array([np.nan, 0.0]), 3)
    check_step(SENSORS, np.array([3.0, 0.0]), 3)


def _servo_reference(params, dt, delta, command):
    """The servo of gra_design.actuator as first written (abs, min and max)."""
    w, rate, stop = params.omega, params.max_rate, params.max_deflection
    e_star, lag, full = rate / w, math.expm1(-w * dt), rate * dt
    out = []
    for d, u in zip(delta, command, strict=True):
        err = u - d
        if abs(err) <= e_star:
            change = -err * lag
        else:
            t1 = (abs(err) - e_star) / rate
            travel = full if t1 >= dt else (abs(err) - e_star) - e_star * math.expm1(
                -w * (dt - t1))
            change = math.copysign(travel, err)
        out.append(min(max(d + change, -stop), stop))
    return out


def test_servo_and_follow_steppers_are_the_reference_formulas_bit_for_bit():
    params, dt = ActuatorParams(), 0.005
    servo, follow = servo_stepper(params, dt), follow_stepper(params, dt)
    stop, step = params.max_deflection, params.max_rate * dt
    rng = np.random.default_rng(7)
    for _ in range(3000):
        delta = rng.uniform(-0.6, 0.6, 3).tolist()
        near = (np.array(delta) + rng.uniform(-0.05, 0.05, 3)).tolist()
        command = [near[0], rng.uniform(-0.7, 0.7), [0.0, -0.0, np.nan, stop][rng.integers(4)]]
        got, want = servo(delta, command), _servo_reference(params, dt, delta, command)
        assert np.array_equal(got, want, equal_nan=True)
        assert [math.copysign(1.0, v) for v in got] == [math.copysign(1.0, v) for v in want]
        target = [command[0], -0.0, rng.uniform(-1.0, 1.0)]
        want = np.clip(np.array(delta) + np.clip(np.array(target) - delta, -step, step),
                       -stop, stop)
        got = np.array(follow(delta, target))
        assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))


def test_plant_takes_a_row_of_any_numeric_type():
    from gra_plant.runtime import PlantRuntime

    sc = load_scenario("normal")
    a, b = PlantRuntime(sc), PlantRuntime(sc)
    for k in range(5):
        a.output_rows(), b.output_rows()
        a.advance(np.array([k, k * sc.dt, 0.01, -0.02, 0.03, 0.0, 0.0, 0.0]))
        # the same values in a strided view: copied before the product, so the same bits
        b.advance(np.repeat([k, k * sc.dt, 0.01, -0.02, 0.03, 0.0, 0.0, 0.0], 2)[::2])
    np.testing.assert_array_equal(a.x, b.x)
    c = PlantRuntime(sc)
    c.output_rows()
    c.advance(np.array([0, 0, 0, 0, 0, 0, 0, 0]))  # integers: converted, then stepped
    with pytest.raises(ValueError):
        c.output_rows()
        c.advance(np.array([1.0, sc.dt, 0.0, 0.0]))  # two deflections: refused by the copy


def test_the_estimates_do_not_depend_on_taking_the_diagnosis(lip):
    """The diagnoser is stepped at the next step's inputs when ``diagnose`` is not called:
    the same estimates, and the same diagnosis once it is asked for."""
    sc, rows = lip
    from gra_observer.runtime import ObserverRuntime
    from gra_plant.runtime import plant_models

    nominal = plant_models(sc)[0]
    taken, lazy = ObserverRuntime(sc, nominal), ObserverRuntime(sc, nominal)
    for k, (sensors, (command, reference), state, est, _, _, _) in enumerate(rows):
        for obs in (taken, lazy):
            got_state, got_est = obs.on_inputs(sensors, command, reference)
            np.testing.assert_array_equal(got_state, state)
            np.testing.assert_array_equal(got_est, est)
        row = taken.diagnose()
        assert row[0] == k
        assert taken.diagnose() is row  # once per step: a second call gives the same row
    np.testing.assert_array_equal(lazy.diagnosis_row(), taken.diagnose())
    assert taken.diagnoser.kind == lazy.diagnoser.kind != 0  # the lock is identified


def test_the_controller_takes_the_diagnosis_of_the_step_before(lip):
    sc, rows = lip
    from gra_controller.runtime import ControllerRuntime
    from gra_plant.runtime import plant_models

    ctrl = ControllerRuntime(sc, plant_models(sc)[0], "ftc")
    sensors, _, state, est, diag, _, _ = rows[0]
    assert diag is None  # none before step 0
    ctrl.on_estimates(sensors, state, est, None)
    sensors, _, state, est, _, _, _ = rows[1]
    same_step = rows[2][4]  # the row of step 1, which step 2 takes
    assert same_step[0] == 1
    with pytest.raises(StepError, match="observer/diagnosis: expected step 0, got 1"):
        ctrl.on_estimates(sensors, state, est, same_step)
