"""The fault's own OFC amplitude behind a rate-limited surface's motion
(:mod:`gra_observer.rate_limit`), checked against the actuator bank that makes the motion."""

import math

import numpy as np
import pytest

from gra_design.actuator import ActuatorParams
from gra_faults.bank import ActuatorBank
from gra_faults.faults import FaultSpec
from gra_observer.rate_limit import SLOPE_MIN, clipped, fault_amplitude, realised

DEG = math.pi / 180.0
DT = 0.005
ONSET = 1.0
SETTLE = 30


def _bank_run(kind, amplitude, frequency, healthy=3 * DEG, duration=3.0):
    """The bank's roa under an OFC from ONSET, its command a 1.5 Hz sine: sample times,
    healthy deflections and surface positions, from one sample before the onset on, the
    limits, and the fault's complex amplitude on those times."""
    params = ActuatorParams()
    bank = ActuatorBank(params, DT)
    bank.schedule(FaultSpec("roa", kind, amplitude=amplitude, frequency=frequency,
                            start_time=ONSET))
    t, u_h, delta = [], [], []
    for k in range(int(round(duration / DT))):
        bank.advance(k, k * DT, [healthy * math.sin(2 * math.pi * 1.5 * k * DT), 0.0, 0.0])
        t.append((k + 1) * DT)  # the bank's target is for the end of the step
        u_h.append(float(bank.healthy_deflection[0]))
        delta.append(float(bank.deflection[0]))
    first = int(np.searchsorted(t, ONSET + 1e-9)) - 1
    # A sin(w (t - t0)) = Re(beta exp(j w t)), t0 the time the bank started the fault
    beta = -1j * amplitude * np.exp(-2j * math.pi * frequency * bank._since[0])
    return (np.array(t[first:]), np.array(u_h[first:]), np.array(delta[first:]),
            params.max_rate * DT, params.max_deflection, complex(beta))


def _fundamental(t, q, f):
    w = 2 * math.pi * f
    R = np.column_stack([np.cos(w * t), -np.sin(w * t)])
    a, b = np.linalg.lstsq(R, q, rcond=None)[0]
    return complex(a, b)


@pytest.mark.parametrize("kind", ["ofc_liquid", "ofc_solid"])
@pytest.mark.parametrize(("amp_deg", "freq"), [(2.0, 7.0), (1.5, 9.0)])
def test_recovers_the_amplitude_the_bank_was_given(kind, amp_deg, freq):
    # 88 and 85 deg/s asked of an 80 deg/s surface, plus its healthy motion: clipped
    t, u_h, delta, step, stop, truth = _bank_run(kind, amp_deg * DEG, freq)
    solid = kind == "ofc_solid"
    q = delta - (0.0 if solid else u_h)
    alpha = _fundamental(t[SETTLE:], q[SETTLE:], freq)
    assert abs(alpha) < 0.999 * amp_deg * DEG  # the motion is smaller than the fault
    assert clipped(t, u_h, solid, alpha, freq, step, stop)
    # the simulated follower is the bank's: the true fault gives the motion's fundamental
    assert realised(t, u_h, SETTLE, solid, truth, freq, step, stop) == pytest.approx(
        alpha, abs=1e-12)
    found = fault_amplitude(t, u_h, SETTLE, solid, alpha, freq, step, stop)
    assert found is not None
    assert found[0] == pytest.approx(amp_deg * DEG, rel=1e-4)
    beta = found[1]
    assert realised(t, u_h, SETTLE, solid, beta, freq, step, stop) == pytest.approx(
        alpha, abs=1e-4 * abs(alpha))


def test_an_unclipped_oscillation_is_its_own_amplitude():
    t, u_h, delta, step, stop, _ = _bank_run("ofc_liquid", 1.0 * DEG, 5.0)
    alpha = _fundamental(t[SETTLE:], (delta - u_h)[SETTLE:], 5.0)
    assert not clipped(t, u_h, False, alpha, 5.0, step, stop)
    assert fault_amplitude(t, u_h, SETTLE, False, alpha, 5.0, step, stop) == (abs(alpha),
                                                                              alpha)
    assert abs(alpha) == pytest.approx(1.0 * DEG, rel=1e-3)


def test_far_past_the_rate_limit_the_amplitude_is_not_identifiable():
    # 3 deg at 10 Hz asks 2.4 times the rate limit: the surface slews at it all the time,
    # and its motion would be the same for any larger amplitude
    t, u_h, delta, step, stop, _ = _bank_run("ofc_solid", 3.0 * DEG, 10.0)
    alpha = _fundamental(t[SETTLE:], delta[SETTLE:], 10.0)
    assert fault_amplitude(t, u_h, SETTLE, True, alpha, 10.0, step, stop) is None
    bigger = realised(t, u_h, SETTLE, True, 4.0 * DEG * 1j, 10.0, step, stop)
    assert abs(abs(bigger) / abs(alpha) - 1.0) < 0.1 * SLOPE_MIN


def test_bad_arguments_are_named():
    t = np.arange(10) * DT
    with pytest.raises(ValueError, match="shapes"):
        fault_amplitude(t, t[:-1], 2, False, 1e-2, 5.0, 0.007, 0.5)
    with pytest.raises(ValueError, match="start must be in"):
        fault_amplitude(t, t, 9, False, 1e-2, 5.0, 0.007, 0.5)
    with pytest.raises(ValueError, match="max_step and stop"):
        fault_amplitude(t, t, 2, False, 1e-2, 5.0, 0.0, 0.5)
    assert fault_amplitude(t, t, 2, False, 0j, 5.0, 0.007, 0.5) is None


def test_samples_that_cannot_resolve_the_tone_give_no_amplitude():
    # two fit samples half a period apart: sin is 0 at both, the tone's phase is unknown
    f = 5.0
    t = np.array([-0.1, 0.0, 0.1])
    u_h = np.zeros(3)
    assert realised(t, u_h, 1, True, 0.1 + 0j, f, 1e-3, 0.5) == 0j
    assert fault_amplitude(t, u_h, 1, True, 0.1 + 0j, f, 1e-3, 0.5) is None
