"""The fault service under fuzzing: thousands of random requests during one lockstep run.

``hypothesis`` draws the requests: the real surfaces and kinds, but also empty, unicode and
very long strings; NaN, infinities, huge and negative numbers; start times in the past, near
now and in the far future; OFC frequencies past Nyquist.  They go to the live fault node of one
paced graph run, one after the other.  Then, from the bag alone:

* every request is recorded, as it arrived (a ROS string ends at its first NUL);
* every request an independent statement of the rules finds invalid is refused, with a reason
  naming one of the fields at fault, and every valid one is accepted and scheduled exactly at
  the first step at or after its start time (0 s: the next step);
* no step is lost or repeated;
* the recorded trajectory equals the monolithic loop's given only the accepted requests, each
  at the step the node took it.
"""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gra_bag import read_bag
from gra_contract.scenario import FaultEvent, load_scenario
from gra_contract.topics import (
    DEFLECTION,
    FAULT_KINDS,
    FAULT_TRUTH,
    LOADS,
    SENSORS,
    STATE,
    SURFACES,
    TOPICS,
)
from gra_design.actuator import ActuatorParams
from gra_sil.loop import run as run_loop
from graphrun import GRA_SIL, FaultClient, assert_rows_equal, child_env, run_info

REQUESTS = 2000
SCENARIO, CONTROLLER = "normal", "ol"
#: Simulated seconds and pacing: the run must outlast the requests' round trips.  They are
#: drawn before the run starts: drawing 2,000 took 16 s on a machine throttled to a third of
#: its speed, and inside the run it made the requests outlast a 40 s run (CI, 2026-12-22).
DURATION, SPEED = 20.0, 0.5
FIELDS = ("surface", "kind", "value", "amplitude", "frequency", "start_time")



# -- the requests -------------------------------------------------------------------------------
_odd_text = st.one_of(
    st.just(""), st.text(max_size=12), st.text(min_size=2000, max_size=4000),
    st.sampled_from(["ROA", " roa", "roa\x00x", "rôa", "ria\n", "😀"]),
)
_number = st.one_of(
    st.floats(-1.0, 1.0), st.floats(0.0, 0.5), st.just(0.0),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0]),
    st.floats(allow_nan=True, allow_infinity=True),
)
_frequency = st.one_of(st.floats(0.0, 120.0), st.sampled_from([99.999, 100.0, 1e6]), _number)
#: Start time relative to now (s): the past, around now, the run's end and far beyond.
_offset = st.one_of(st.floats(-2.0, 2.0), st.sampled_from([-1e-3, 0.0, 5e-3, 1e-2]),
                    st.floats(DURATION - 5.0, DURATION + 5.0))
_start = st.one_of(
    st.tuples(st.just("next"), st.just(0.0)), st.tuples(st.just("rel"), _offset),
    st.tuples(st.just("abs"), _number),
    st.tuples(st.just("abs"), st.sampled_from([1e9, 1e300, math.inf, math.nan, -5.0])),
)


@st.composite
def wild_requests(draw):
    return {
        "surface": draw(st.one_of(st.sampled_from(SURFACES), _odd_text)),
        "kind": draw(st.one_of(st.sampled_from(tuple(FAULT_KINDS)), _odd_text)),
        "value": draw(_number), "amplitude": draw(_number), "frequency": draw(_frequency),
        "start": draw(_start),
    }


@st.composite
def plausible_requests(draw):
    """Mostly valid requests, near the limits, so that many faults are really scheduled."""
    return {
        "surface": draw(st.sampled_from(SURFACES)),
        "kind": draw(st.sampled_from(tuple(FAULT_KINDS))),
        "value": draw(st.one_of(st.floats(-0.5, 0.5), st.floats(0.0, 1.0))),
        "amplitude": draw(st.floats(0.0, 0.5)), "frequency": draw(st.floats(0.0, 101.0)),
        "start": draw(st.one_of(st.tuples(st.just("next"), st.just(0.0)),
                                st.tuples(st.just("rel"), st.floats(-0.01, 1.0)))),
    }


requests = st.one_of(plausible_requests(), wild_requests())


def draw_requests(n: int) -> list[dict]:
    """``n`` requests drawn by ``hypothesis`` (derandomised: the same list every run)."""
    drawn: list[dict] = []

    @settings(max_examples=n, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(requests)
    def draw(req):
        drawn.append(req)

    draw()
    return drawn


# -- the rules, stated independently of the fault node -------------------------------------------
def violations(req: dict, now: float, rate: float, n_steps: int, max_deflection: float
               ) -> set[str]:
    """The fields a request breaks the documented rules with (empty: it must be accepted)."""
    dt = 1.0 / rate
    bad = set()
    if req["surface"] not in SURFACES:
        bad.add("surface")
    if req["kind"] not in FAULT_KINDS:
        bad.add("kind")
    for name in ("value", "amplitude", "frequency", "start_time"):
        if not math.isfinite(req[name]) or (name != "value" and req[name] < 0):
            bad.add(name)
    if bad:  # each field alone breaks these; the rest need them all well-formed
        return bad
    kind, start = req["kind"], req["start_time"]
    if kind == "loe" and not 0.0 <= req["value"] <= 1.0:
        bad.add("value")
    if kind == "lip" and abs(req["value"]) > max_deflection:
        bad.add("value")
    if kind.startswith("ofc"):
        if req["amplitude"] > max_deflection:
            bad.add("amplitude")
        if not 0.0 < req["frequency"] < rate / 2:
            bad.add("frequency")
    too_late = start * rate - 1e-9 > n_steps - 1
    if start != 0.0 and (too_late or start < now - dt * (1 + 1e-9)):
        bad.add("start_time")
    return bad


def expected_step(start: float, now: float, dt: float) -> int:
    """The step a valid request takes effect at: the first at or after its start, not past."""
    k_now = round(now / dt)
    if start == 0.0:
        return k_now
    return max(k_now, math.ceil((start - now) / dt - 1e-9) + k_now)


def _wire(text: str) -> str:
    return text.split("\x00", 1)[0]  # a CDR string ends at its first NUL


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


@pytest.mark.timeout(300)
def test_fault_service_refuses_exactly_the_invalid_requests_and_keeps_the_trajectory(
        domain, tmp_path):
    sc = load_scenario(SCENARIO).with_overrides(duration=DURATION)
    dt, n_steps = sc.dt, sc.n_steps
    max_deflection = ActuatorParams.from_mapping(sc.actuator).max_deflection
    bag_path = tmp_path / "fuzz.mcap"
    drawn = draw_requests(REQUESTS)
    proc = subprocess.Popen(
        [*GRA_SIL, "run", SCENARIO, "--controller", CONTROLLER, "--bag", str(bag_path),
         "--domain", str(int(domain)), "--duration", str(DURATION), "--speed", str(SPEED),
         "--quiet"], env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sent: list[dict] = []
    answers = []
    client = None
    try:
        run_info(bag_path)
        client = FaultClient(domain)
        now = client.status().sim_time
        while now <= 0.2:
            assert proc.poll() is None, "run ended early"
            now = client.status().sim_time

        for req in drawn:
            if len(sent) % 100 == 0:
                now = client.status().sim_time
                assert now < DURATION - 1.0, f"the run ends before request {len(sent)}"
            how, x = req.pop("start")
            req["start_time"] = {"next": 0.0, "rel": now + x, "abs": x}[how]
            sent.append(req)
            answers.append(client.inject(**req))
        client.close()
        out, err = proc.communicate(timeout=120)
    finally:
        if client is not None:
            client.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    assert len(sent) >= REQUESTS

    bag = read_bag(bag_path)
    events = bag.raw["/gra/faults/events"].decode()
    assert [e.seq for e in events] == list(range(1, len(sent) + 1)), "a request was not recorded"
    accepted: dict[int, list[FaultEvent]] = {}
    n_refused = 0
    for req, resp, ev in zip(sent, answers, events, strict=True):
        wire = {**req, "surface": _wire(req["surface"]), "kind": _wire(req["kind"])}
        assert (ev.surface, ev.kind) == (wire["surface"], wire["kind"])
        assert all(_same(getattr(ev, f), wire[f]) for f in FIELDS[2:]), (wire, ev)
        assert (ev.success, ev.message) == (resp.success, resp.message)
        bad = violations(wire, ev.sim_time, sc.rate, n_steps, max_deflection)
        if bad:
            n_refused += 1
            assert not resp.success, f"accepted although {sorted(bad)} are invalid: {wire}"
            assert math.isnan(resp.effective_time)
            assert any(name in resp.message for name in bad), (sorted(bad), resp.message)
            assert len(resp.message) < 400, "the reason should quote, not repeat, the input"
            continue
        assert resp.success, f"refused a valid request {wire}: {resp.message}"
        k = expected_step(wire["start_time"], ev.sim_time, dt)
        assert abs(resp.effective_time - k * dt) < 1e-9 * dt + 1e-12, (wire, resp.effective_time)
        accepted.setdefault(ev.step + 1, []).append(FaultEvent(**{f: wire[f] for f in FIELDS}))
    n_ok = sum(map(len, accepted.values()))
    assert n_ok > 100 and n_refused > 500, (n_ok, n_refused)

    for topic in TOPICS:
        k = bag.arrays[topic.name].column("k")
        assert np.array_equal(k, np.arange(n_steps)), f"{topic.name}: a step lost or repeated"

    loop = run_loop(sc, CONTROLLER, requests=accepted)
    for topic in (STATE, SENSORS, LOADS, DEFLECTION, FAULT_TRUTH):
        assert_rows_equal(bag.arrays[topic.name].data, loop.arrays[topic.key], topic.key)
