"""Actuator servo, Table 1 faults with their Eq. 3 truth, and the fault schedule."""

import math

import numpy as np
import pytest

from gra_contract.topics import FAULT_KINDS, FAULT_TRUTH_FIELDS, SURFACES
from gra_design.actuator import ActuatorError, ActuatorParams, follow_target, servo_step
from gra_faults.bank import ActuatorBank
from gra_faults.faults import FaultError, FaultSpec

DT = 0.005
P = ActuatorParams()
RATE = math.radians(80.0)
STOP = math.radians(30.0)
deg = math.radians


def run(bank, commands, k0=0):
    """Step a bank through a (n, 3) command array; return deflections, rates, truths, healthy."""
    out = {"d": [], "r": [], "truth": [], "h": []}
    for i, u in enumerate(np.atleast_2d(commands)):
        k = k0 + i
        d, r = bank.step(k, k * bank.dt, u)
        out["d"].append(d)
        out["r"].append(r)
        out["truth"].append(bank.truth())
        out["h"].append(bank.healthy_deflection)
    return {key: np.array(val) for key, val in out.items()}


def held(u, n):
    return np.tile(np.asarray(u, dtype=float), (n, 1))


def truth_of(truth, surface):
    i = SURFACES.index(surface)
    return truth[..., 3 * i], truth[..., 3 * i + 1], truth[..., 3 * i + 2]


# -- parameters ---------------------------------------------------------------------------------
def test_default_params_are_the_papers_limits():
    assert P.bandwidth_hz == 8.0
    assert P.max_deflection == pytest.approx(STOP)
    assert P.max_rate == pytest.approx(RATE)
    assert P.omega == pytest.approx(2 * math.pi * 8.0)
    p = ActuatorParams(max_rate="60 deg/s", max_deflection="25deg", bandwidth_hz=5)
    assert (p.max_rate, p.max_deflection) == pytest.approx((deg(60), deg(25)))


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"bandwidth_hz": 0.0}, "bandwidth_hz"),
        ({"max_rate": -1.0}, "max_rate"),
        ({"max_deflection": math.nan}, "max_deflection"),
        ({"max_rate": "80 furlongs"}, "max_rate"),
        ({"max_rate": "80deg"}, "max_rate: '80deg' is an angle; expected an angular rate"),
        ({"bandwidth_hz": "8 rad/s"}, "bandwidth_hz: '8 rad/s' is an angular rate"),
    ],
)
def test_bad_params_refused(kwargs, needle):
    with pytest.raises(ActuatorError, match=needle):
        ActuatorParams(**kwargs)


def test_params_from_mapping_names_unknown_keys():
    assert ActuatorParams.from_mapping({"bandwidth_hz": 6}).bandwidth_hz == 6.0
    assert ActuatorParams.from_mapping({"max_deflection": "25deg"}).max_deflection == deg(25)
    with pytest.raises(ActuatorError, match=r"^actuator\.bandwith: unknown key \(known: "):
        ActuatorParams.from_mapping({"bandwith": 6})
    with pytest.raises(ActuatorError, match=r"^actuator\.max_rate: must be > 0 rad/s"):
        ActuatorParams.from_mapping({"max_rate": "-1 deg/s"})


def test_fault_spec_takes_units_of_its_kind():
    assert FaultSpec("roa", "lip", value="5deg", start_time="300ms").value == deg(5)
    assert FaultSpec("roa", "loe", value="50%").value == 0.5
    ofc = FaultSpec("roa", "ofc_solid", amplitude="2deg", frequency="7Hz")
    assert (ofc.amplitude, ofc.frequency) == (deg(2), 7.0)


# -- healthy servo ------------------------------------------------------------------------------
def test_servo_small_step_is_first_order_with_the_bandwidth_time_constant():
    dt, step = 1e-4, deg(0.5)  # omega * 0.5 deg = 25 deg/s: below the rate limit
    bank = ActuatorBank(P, dt)
    res = run(bank, held([step, -step, 0.0], 2000))
    t_end = dt * np.arange(1, 2001)
    np.testing.assert_allclose(res["d"][:, 0], step * -np.expm1(-P.omega * t_end), rtol=1e-10)
    np.testing.assert_allclose(res["d"][:, 1], -res["d"][:, 0], rtol=0, atol=0)
    t63 = t_end[np.argmax(res["d"][:, 0] >= step * (1 - math.exp(-1)))]
    assert t63 == pytest.approx(1 / P.omega, abs=dt)
    assert np.all(res["d"][:, 2] == 0.0)


def test_servo_is_exact_through_the_rate_limit_transition():
    # A 10 deg step: rate-limited until the error falls to max_rate / omega, then exponential.
    # The continuous solution is known in closed form, and each step must land on it exactly.
    u = deg(10.0)
    e_star = RATE / P.omega
    t1 = (u - e_star) / RATE
    bank = ActuatorBank(P, DT)
    res = run(bank, held([u, 0, 0], 60))
    t = DT * np.arange(1, 61)
    exact = np.where(t <= t1, RATE * t, u - e_star * np.exp(-P.omega * (t - t1)))
    np.testing.assert_allclose(res["d"][:, 0], exact, rtol=0, atol=1e-12)
    assert not np.isclose(t1 / DT, round(t1 / DT))  # the transition falls inside a step


def test_rate_limit_and_saturation_hold_under_large_commands():
    bank = ActuatorBank(P, DT)
    res = run(bank, held([deg(60), -deg(45), deg(29)], 200))
    assert np.all(np.abs(res["r"]) <= RATE * (1 + 1e-12))
    assert np.all(np.abs(res["d"]) <= STOP)
    assert np.max(np.abs(res["r"][:, 0])) == pytest.approx(RATE)
    assert res["d"][-1, 0] == STOP and res["d"][-1, 1] == -STOP
    assert res["d"][-1, 2] == pytest.approx(deg(29), abs=1e-9)
    # Reaching the stop takes at least 30 deg / 80 deg/s.
    first = np.argmax(res["d"][:, 0] >= STOP)
    assert (first + 1) * DT >= STOP / RATE - 1e-12
    np.testing.assert_allclose(res["r"][1:], np.diff(res["d"], axis=0) / DT, rtol=1e-12)


def test_servo_helpers_validate():
    with pytest.raises(ActuatorError, match="dt"):
        servo_step(np.zeros(3), np.zeros(3), P, 0.0)
    with pytest.raises(ActuatorError, match="shape"):
        servo_step(np.zeros(3), np.zeros(2), P, DT)
    moved = follow_target(np.zeros(2), np.array([1.0, -0.0001]), P, DT)
    np.testing.assert_allclose(moved, [RATE * DT, -0.0001])


# -- faults -------------------------------------------------------------------------------------
def test_healthy_truth_is_unit_effectiveness_and_no_additive_fault():
    bank = ActuatorBank(P, DT)
    np.testing.assert_array_equal(bank.truth(), np.tile([0.0, 1.0, 0.0], 3))
    res = run(bank, held([deg(3), deg(-2), deg(1)], 100))
    assert res["truth"].shape == (100, len(FAULT_TRUTH_FIELDS)) == (100, 9)
    for s in SURFACES:
        kind, l_eq, fa = truth_of(res["truth"], s)
        assert np.all(kind == 0) and np.all(l_eq == 1.0)
        assert np.abs(fa).max() < 1e-15
    np.testing.assert_array_equal(res["d"], res["h"])


def test_loe_halves_the_steady_deflection():
    bank = ActuatorBank(P, DT)
    bank.schedule(FaultSpec("roa", "loe", value=0.5))
    res = run(bank, held([deg(4), deg(4), 0], 300))
    assert res["d"][-1, 0] == pytest.approx(0.5 * res["d"][-1, 1], rel=1e-12)
    assert res["d"][-1, 0] == pytest.approx(deg(2), rel=1e-9)
    kind, l_eq, fa = truth_of(res["truth"], "roa")
    assert np.all(kind == FAULT_KINDS["loe"]) and np.all(l_eq == 0.5)
    assert np.abs(fa).max() < 1e-15
    np.testing.assert_allclose(res["d"][:, 0], 0.5 * res["h"][:, 0], rtol=1e-15)


def test_lip_reaches_the_lock_at_the_rate_limit_and_stays():
    bank = ActuatorBank(P, DT)
    bank.schedule(FaultSpec("roa", "lip", value=deg(5)))
    commands = held([0, 0, 0], 400)
    commands[200:, 0] = deg(-20)  # the controller tries to move the locked surface
    res = run(bank, commands)
    d = res["d"][:, 0]
    n_travel = math.ceil(deg(5) / (RATE * DT) - 1e-9)
    assert np.all(np.abs(res["r"][:, 0]) <= RATE * (1 + 1e-12))
    assert d[n_travel - 2] < deg(5) and d[n_travel - 1] == pytest.approx(deg(5), abs=1e-15)
    assert np.all(d[n_travel - 1 :] == pytest.approx(deg(5), abs=1e-15))
    kind, l_eq, fa = truth_of(res["truth"], "roa")
    assert np.all(kind == FAULT_KINDS["lip"]) and np.all(l_eq == 0.0)
    np.testing.assert_array_equal(fa, d)
    assert res["h"][-1, 0] == pytest.approx(deg(-20), abs=1e-6)  # the servo itself still works


def test_mid_flight_lock_and_clear():
    bank = ActuatorBank(P, DT)
    commands = held([deg(12), 0, 0], 600)
    bank.schedule(FaultSpec("roa", "lip", value=deg(-4), start_time=1.0))
    bank.schedule(FaultSpec("roa", "none", start_time=2.0))
    res = run(bank, commands)
    d, rate = res["d"][:, 0], res["r"][:, 0]
    assert d[198] == pytest.approx(deg(12), abs=1e-9)
    # From 12 deg to -4 deg at the rate limit: 16 / 80 s = 40 steps.
    assert np.all(rate[200:240] == pytest.approx(-RATE))
    assert d[239] == pytest.approx(deg(-4), abs=1e-12) and np.all(rate[240:400] == 0.0)
    # Cleared at 2 s: back to the healthy servo output (12 deg) at the rate limit.
    assert np.all(rate[400:440] == pytest.approx(RATE))
    assert d[-1] == pytest.approx(deg(12), abs=1e-12)
    kind, l_eq, fa = truth_of(res["truth"], "roa")
    assert np.all(kind[200:400] == 1) and np.all(kind[400:] == 0) and np.all(kind[:200] == 0)
    assert np.all(l_eq[400:] == 1.0)
    # While returning, the surface is not where the healthy servo is: f_a carries the gap.
    np.testing.assert_allclose(fa[400:], d[400:] - res["h"][400:, 0], rtol=0, atol=1e-15)
    assert fa[400] < -deg(10) and abs(fa[-1]) < 1e-12


def zero_crossing_frequency(x, dt):
    s = np.signbit(x)
    crossings = np.flatnonzero(s[1:] != s[:-1])
    # Interpolate each crossing time; frequency from the mean half-period.
    tc = (crossings + x[crossings] / (x[crossings] - x[crossings + 1])) * dt
    return 1.0 / (2.0 * np.mean(np.diff(tc)))


def test_solid_ofc_frequency_amplitude_and_rate_clipping():
    bank = ActuatorBank(P, DT)
    bank.schedule(FaultSpec("roa", "ofc_solid", amplitude=deg(2), frequency=7.0))
    res = run(bank, held([deg(6), 0, 0], 600))
    d = res["d"][100:, 0]
    assert zero_crossing_frequency(d, DT) == pytest.approx(7.0, rel=1e-3)
    # 2 deg at 7 Hz needs 88 deg/s: the 80 deg/s limit clips it slightly.
    assert 2 * math.pi * 7.0 * deg(2) > RATE
    assert np.max(np.abs(res["r"][:, 0])) == pytest.approx(RATE)
    assert deg(1.8) < np.max(np.abs(d)) <= deg(2)
    kind, l_eq, fa = truth_of(res["truth"], "roa")
    assert np.all(kind == FAULT_KINDS["ofc_solid"]) and np.all(l_eq == 0.0)
    np.testing.assert_array_equal(fa, res["d"][:, 0])


def test_liquid_ofc_adds_the_oscillation_to_the_servo_output():
    bank = ActuatorBank(P, DT)
    bank.schedule(FaultSpec("ria", "ofc_liquid", amplitude=deg(1), frequency=5.0, start_time=0.5))
    res = run(bank, held([0, deg(3), 0], 500))
    t_end = DT * np.arange(1, 501)
    kind, l_eq, fa = truth_of(res["truth"], "ria")
    assert np.all(kind[:100] == 0) and np.all(kind[100:] == FAULT_KINDS["ofc_liquid"])
    assert np.all(l_eq == 1.0)
    # 1 deg at 5 Hz needs 31 deg/s, well within the limit: f_a is exactly the oscillation.
    np.testing.assert_allclose(
        fa[100:], deg(1) * np.sin(2 * np.pi * 5.0 * (t_end[100:] - 0.5)), rtol=0, atol=1e-12
    )
    assert zero_crossing_frequency(fa[100:], DT) == pytest.approx(5.0, rel=1e-3)
    np.testing.assert_allclose(res["d"][:, 1], res["h"][:, 1] + fa, rtol=0, atol=1e-15)


# -- bad requests -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("fields", "needle"),
    [
        ({"surface": "flap", "kind": "lip"}, "surface"),
        ({"surface": "roa", "kind": "stuck"}, "kind"),
        ({"surface": "roa", "kind": ["lip"]}, "kind"),
        ({"surface": "roa", "kind": "lip", "value": math.nan}, "value"),
        ({"surface": "roa", "kind": "lip", "value": math.inf}, "value"),
        ({"surface": "roa", "kind": "ofc_solid", "amplitude": math.nan, "frequency": 1},
         "amplitude"),
        ({"surface": "roa", "kind": "ofc_solid", "amplitude": 0.01, "frequency": -math.inf},
         "frequency"),
        ({"surface": "roa", "kind": "lip", "start_time": math.nan}, "start_time"),
        ({"surface": "roa", "kind": "loe", "value": 1.5}, "value"),
        ({"surface": "roa", "kind": "loe", "value": -0.1}, "value"),
        ({"surface": "roa", "kind": "ofc_solid", "amplitude": 0.01, "frequency": -2.0},
         "frequency"),
        ({"surface": "roa", "kind": "ofc_liquid", "amplitude": -0.01, "frequency": 2.0},
         "amplitude"),
        ({"surface": "roa", "kind": "ofc_liquid", "amplitude": 0.01, "frequency": 0.0},
         "frequency"),
        ({"surface": "roa", "kind": "lip", "start_time": -1.0}, "start_time"),
        ({"surface": "re", "kind": "lip", "value": "5 parsec"}, "value"),
        ({"surface": "roa", "kind": "lip", "start_time": "5deg"},
         "start_time: '5deg' is an angle; expected a time (s, ms)"),
        ({"surface": "roa", "kind": "lip", "value": "300ms"},
         "value: '300ms' is a time; expected an angle (rad, deg)"),
        ({"surface": "roa", "kind": "loe", "value": "5deg"}, "value: '5deg' is an angle"),
        ({"surface": "roa", "kind": "ofc_solid", "amplitude": "1deg", "frequency": "7 rad/s"},
         "frequency: '7 rad/s' is an angular rate; expected a frequency (Hz)"),
    ],
)
def test_bad_fault_spec_refused_naming_the_field(fields, needle):
    with pytest.raises(FaultError) as err:
        FaultSpec(**fields)
    assert needle in str(err.value)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        (FaultSpec("roa", "lip", value=deg(30.5)), "value"),
        (FaultSpec("roa", "lip", value=-deg(31)), "value"),
        (FaultSpec("ria", "ofc_solid", amplitude=deg(31), frequency=7.0), "amplitude"),
        (FaultSpec("re", "ofc_liquid", amplitude=deg(1), frequency=100.0), "frequency"),
    ],
)
def test_schedule_refuses_faults_beyond_the_actuator_and_changes_nothing(spec, needle):
    bank = ActuatorBank(P, DT)
    with pytest.raises(FaultError) as err:
        bank.schedule(spec)
    assert needle in str(err.value)
    assert bank.pending() == []
    assert all(v["kind"] == "none" for v in bank.active().values())


def test_lock_at_the_stop_is_allowed():
    assert ActuatorBank(P, DT).schedule(FaultSpec("roa", "lip", value=STOP)) == 0.0


# -- scheduling ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("start", "k_first"), [(0.0123, 3), (0.5, 100), (1.0, 200), (0.0, 0)])
def test_future_fault_activates_at_the_first_step_at_or_after_its_start(start, k_first):
    bank = ActuatorBank(P, DT)
    effective = bank.schedule(FaultSpec("re", "lip", value=deg(2), start_time=start))
    assert effective == pytest.approx(k_first * DT, abs=1e-12)
    assert effective >= start - 1e-12
    res = run(bank, held([0, 0, 0], k_first + 3))
    kind, _, _ = truth_of(res["truth"], "re")
    assert np.all(kind[:k_first] == 0) and np.all(kind[k_first:] == FAULT_KINDS["lip"])
    assert bank.active()["re"]["since"] == pytest.approx(effective)


def test_schedule_relative_to_now_and_the_past():
    bank = ActuatorBank(P, DT)
    run(bank, held([0, 0, 0], 100))  # next step is k = 100, t = 0.5
    assert bank.time == pytest.approx(0.5)
    # Up to one step in the past means the next step.
    assert bank.schedule(FaultSpec("roa", "loe", value=0.3, start_time=0.496)) == pytest.approx(0.5)
    assert bank.schedule(FaultSpec("roa", "loe", value=0.3, start_time=0.696), now=0.7) == (
        pytest.approx(0.7)
    )
    with pytest.raises(FaultError, match="start_time"):
        bank.schedule(FaultSpec("roa", "loe", value=0.3, start_time=0.49))
    with pytest.raises(FaultError, match="start_time"):
        bank.schedule(FaultSpec("roa", "loe", value=0.3, start_time=0.6), now=0.7)
    assert len(bank.pending()) == 2
    # A stale 'now' cannot put a fault in the bank's past.
    assert bank.schedule(FaultSpec("ria", "lip", start_time=0.0), now=0.0) == pytest.approx(0.5)


def test_same_time_requests_later_one_wins_and_status_describes():
    bank = ActuatorBank(P, DT)
    bank.schedule(FaultSpec("roa", "lip", value=deg(5), start_time=0.1))
    bank.schedule(FaultSpec("roa", "loe", value=0.25, start_time=0.1))
    bank.schedule(FaultSpec("re", "ofc_solid", amplitude=deg(2), frequency=7, start_time=0.3))
    text = bank.status()
    assert "pending" in text and "re ofc_solid 2.00 deg at 7 Hz at 0.300 s" in text
    run(bank, held([0, 0, 0], 21))
    active = bank.active()
    assert active["roa"]["kind"] == "loe" and active["roa"]["value"] == 0.25
    assert active["roa"]["since"] == pytest.approx(0.1) and active["ria"]["since"] is None
    assert [p["surface"] for p in bank.pending()] == ["re"]
    assert "roa: loe l=0.25 since 0.100 s" in bank.status() and "ria: healthy" in bank.status()
    active, pending = bank.describe()
    assert [a["surface"] for a in active] == list(SURFACES)
    assert active[0]["kind"] == "loe" and active[0]["effective_time"] == pytest.approx(0.1)
    assert active[1]["kind"] == "none" and active[1]["effective_time"] == 0.0
    assert pending == bank.pending() and pending[0]["effective_time"] == pytest.approx(0.3)


# -- step validation ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("k", "t", "u", "needle"),
    [
        (1, DT, [0, math.nan, 0], "u_cmd[1] (ria)"),
        (1, DT, [0, 0, math.inf], "u_cmd[2] (re)"),
        (1, DT, [0, 0], "shape"),
        (1, DT, [[0, 0, 0]], "shape"),
        (2, 2 * DT, [0, 0, 0], "k=2"),
        (0, 0.0, [0, 0, 0], "k=0"),
        (1, 1.5 * DT, [0, 0, 0], "off the step grid"),
        (-1, DT, [0, 0, 0], "k must"),
    ],
)
def test_bad_steps_refused_and_bank_unchanged(k, t, u, needle):
    bank = ActuatorBank(P, DT)
    bank.step(0, 0.0, np.array([deg(5), 0, 0]))
    before = (bank.deflection, bank.truth(), bank.time)
    with pytest.raises(FaultError) as err:
        bank.step(k, t, np.array(u, dtype=float))
    assert needle in str(err.value)
    np.testing.assert_array_equal(bank.deflection, before[0])
    np.testing.assert_array_equal(bank.truth(), before[1])
    assert bank.time == before[2]
    bank.step(1, DT, np.zeros(3))  # still usable


def test_bank_constructor_and_reset():
    with pytest.raises(ActuatorError, match="dt"):
        ActuatorBank(P, 0.0)
    with pytest.raises(ActuatorError, match="params"):
        ActuatorBank({"max_rate": 1.0}, DT)
    bank = ActuatorBank(P, DT, t0=2.0)
    bank.schedule(FaultSpec("roa", "lip", value=deg(1), start_time=2.0))
    bank.step(7, 2.0, np.zeros(3))
    assert bank.truth()[0] == FAULT_KINDS["lip"]
    bank.reset()
    assert bank.time == 0.0 and bank.pending() == [] and bank.truth()[0] == 0
    np.testing.assert_array_equal(bank.deflection, np.zeros(3))


# -- requests as the fault service takes them (gra_faults.faults.resolve_request) --------------
def _runtime_at(step: int, duration: float = 10.0):
    from gra_contract.scenario import load_scenario
    from gra_faults.runtime import FaultRuntime

    sc = load_scenario("normal").with_overrides(duration=duration)
    rt = FaultRuntime(sc)
    for k in range(step):
        rt.on_command(np.array([k, k * sc.dt, 0.0, 0.0, 0.0]))
    return sc, rt


def test_start_time_zero_means_the_next_step_whenever_the_request_comes():
    from gra_contract.scenario import FaultEvent
    from gra_faults.faults import NEXT_STEP, resolve_request

    sc, rt = _runtime_at(400)
    event = FaultEvent(surface="roa", kind="none", start_time=NEXT_STEP)
    resolved = resolve_request(event, rt.now, sc.rate, sc.n_steps)
    assert resolved.start_time == rt.now == 400 * sc.dt
    assert rt.inject(resolved) == pytest.approx(400 * sc.dt, abs=1e-12)
    # Any other start more than a step in the past is still refused, naming the field.
    with pytest.raises(FaultError, match="start_time 0.1 s is more than one step"):
        rt.inject(resolve_request(FaultEvent("roa", "none", start_time=0.1), rt.now, sc.rate,
                                  sc.n_steps))


@pytest.mark.parametrize("start", [10.0, 9.9951, 1e9, 1e308])
def test_start_after_the_last_step_is_refused_without_overflow(start):
    # 1e308 once overflowed the bank's step arithmetic and killed the fault node.
    from gra_contract.scenario import FaultEvent
    from gra_faults.faults import resolve_request

    sc, rt = _runtime_at(10)
    with pytest.raises(FaultError, match=r"after the last step of the run \(t = 9.995 s\)"):
        resolve_request(FaultEvent("roa", "lip", start_time=start), rt.now, sc.rate, sc.n_steps)
    ok = resolve_request(FaultEvent("roa", "lip", start_time=9.995), rt.now, sc.rate, sc.n_steps)
    assert rt.inject(ok) == pytest.approx(9.995)


def test_random_requests_refused_exactly_by_the_rules_in_process():
    """The fuzz test's requests and rules, on a fault runtime in this process (fast)."""
    from hypothesis import HealthCheck, given, settings

    from gra_contract.scenario import FaultEvent
    from gra_faults.faults import resolve_request
    from test_fault_fuzz import FIELDS, _wire, expected_step, requests, violations

    sc, rt = _runtime_at(300, duration=20.0)
    max_deflection = ActuatorParams.from_mapping(sc.actuator).max_deflection

    @settings(max_examples=500, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(requests)
    def check(req):
        how, x = req.pop("start")
        req["start_time"] = {"next": 0.0, "rel": rt.now + x, "abs": x}[how]
        wire = {**req, "surface": _wire(req["surface"]), "kind": _wire(req["kind"])}
        bad = violations(wire, rt.now, sc.rate, sc.n_steps, max_deflection)
        event = FaultEvent(**{f: wire[f] for f in FIELDS})
        try:
            effective = rt.inject(resolve_request(event, rt.now, sc.rate, sc.n_steps))
        except FaultError as exc:
            assert bad and any(name in str(exc) for name in bad), (wire, bad, str(exc))
            assert len(str(exc)) < 400
            return
        assert not bad, (wire, bad)
        step = expected_step(wire["start_time"], rt.now, sc.dt)
        assert effective == pytest.approx(step * sc.dt, abs=1e-9 * sc.dt + 1e-12)

    check()


# -- the per-step arithmetic on floats (issue 11) ----------------------------------------------
def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(
        1, b))


def test_scalar_helpers_follow_numpy_to_the_signed_zero():
    """``gra_design.scalar`` replaces numpy on three values: ties, signed zeros, NaN and inf
    must come out as numpy's, or the float code would not be the numpy code's bits."""
    import itertools

    from gra_design.scalar import clip, positive_part, sign

    vals = [-0.0, 0.0, 1.0, -1.0, 0.5, math.nan, math.inf, -math.inf, 1e-300]
    for x, lo, hi in itertools.product(vals, repeat=3):
        assert _same(clip(x, lo, hi), float(np.clip(np.array([x]), lo, hi)[0])), (x, lo, hi)
    for x in vals:
        assert _same(positive_part(x), float(np.maximum(np.array([x]), 0.0)[0])), x
        assert _same(sign(x), float(np.sign(np.array([x]))[0])), x


def test_bank_step_is_the_numpy_formulas_bit_for_bit():
    """The float step of the bank equals the array formulas it replaced (servo, fault target,
    rate-limited follow, Eq. 3 truth) under random commands and every fault kind."""
    bank = ActuatorBank(P, DT)
    for surface, kind, extra in (("roa", "lip", {"value": deg(5)}),
                                 ("ria", "ofc_solid", {"amplitude": deg(2), "frequency": 7.0}),
                                 ("re", "loe", {"value": 0.5})):
        bank.schedule(FaultSpec(surface, kind, start_time=0.1, **extra))
    rng = np.random.default_rng(8)
    healthy, delta = np.zeros(3), np.zeros(3)
    step, stop = P.max_rate * DT, P.max_deflection
    for k in range(400):
        u = deg(20.0) * rng.standard_normal(3)
        d, r = bank.step(k, k * DT, u)
        # Reference: the numpy formulas, with the bank's active faults.
        healthy = servo_step(healthy, u, P, DT)
        faults = bank._faults
        since = [k * DT if s is None else s for s in bank._since]
        target = np.array([f.target(float(h), k * DT + DT, t0)
                           for f, h, t0 in zip(faults, healthy, since, strict=True)])
        moved = delta + np.clip(target - delta, -step, step)
        new = np.clip(moved, -stop, stop)
        np.testing.assert_array_equal(d, new)
        np.testing.assert_array_equal(r, (new - delta) / DT)
        l_eq = np.array([f.effectiveness for f in faults])
        codes = np.array([float(f.code) for f in faults])
        np.testing.assert_array_equal(
            bank.truth(), np.column_stack([codes, l_eq, new - l_eq * healthy]).ravel())
        delta = new
    assert follow_target(np.zeros(2), np.array([1.0, -0.0001]), P, DT).shape == (2,)
