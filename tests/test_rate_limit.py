"""The fault's own OFC amplitude behind a rate-limited surface's motion
(:mod:`gra_observer.rate_limit`), checked against the actuator bank that makes the motion."""

import math

import numpy as np
import pytest

from gra_design.actuator import ActuatorParams
from gra_faults.bank import ActuatorBank
from gra_faults.faults import FaultSpec
from gra_observer.rate_limit import (
    AMPLIFICATION_MAX,
    SLOPE_MIN,
    clipped,
    fault_amplitude,
    realised,
    slope,
    waveform_fit,
)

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


def _noisy_fit(kind, amp_deg, freq, sigma=0.05 * DEG, seed=3, f_start=None):
    """The waveform fit of the bank's motion observed directly (the identity for the
    estimator), with white noise of ``sigma``, started from the fundamental's amplitude:
    ``beta``, the residual per sample (noise variances), the deviation of ``log A`` over
    the one it would have unclipped, and the frequency (started at ``f_start``)."""
    t, u_h, delta, step, stop, _ = _bank_run(kind, amp_deg * DEG, freq)
    solid = kind == "ofc_solid"
    noise = sigma * np.random.default_rng(seed).standard_normal(t.size)
    observed = ((delta - u_h + noise) / sigma)[SETTLE:, None]
    f0 = freq if f_start is None else f_start
    alpha = _fundamental(t[SETTLE:], (delta - (0.0 if solid else u_h) + noise)[SETTLE:], f0)
    _, start = fault_amplitude(t, u_h, SETTLE, solid, alpha, f0, step, stop)
    got = waveform_fit(t, u_h, SETTLE, solid, start, f0, step, stop, observed,
                       lambda d: d[:, None] / sigma)
    assert got is not None
    return got.beta, got.misfit, got.std / got.std_free, got.f


@pytest.mark.parametrize(("kind", "amp_deg", "freq"), [
    ("ofc_solid", 2.0, 9.0), ("ofc_liquid", 2.0, 10.0), ("ofc_liquid", 3.0, 10.0)])
def test_the_waveform_tells_the_amplitude_past_the_rate_limit(kind, amp_deg, freq):
    # 1.4, 1.6 and 2.4 times the rate limit, where the fundamental hardly grows with the
    # amplitude (slope about 0.5, 0.2 and 0); a liquid OFC also takes its surface's healthy
    # motion, more as A grows
    beta, misfit, amplification, _ = _noisy_fit(kind, amp_deg, freq)
    assert amplification <= AMPLIFICATION_MAX
    assert abs(beta) == pytest.approx(amp_deg * DEG, rel=0.015)
    assert misfit < 1.2  # the noise's own: the waveform is explained


def test_far_past_the_rate_limit_a_solid_ofc_is_not_identifiable():
    # 3 deg at 10 Hz solid: the surface slews at its limit all the time, and its motion
    # would be the same for any larger amplitude
    _, _, amplification, _ = _noisy_fit("ofc_solid", 3.0, 10.0)
    assert not amplification <= AMPLIFICATION_MAX
    # nor by its fundamental: it hardly grows with the amplitude
    t, u_h, delta, step, stop, truth = _bank_run("ofc_solid", 3.0 * DEG, 10.0)
    assert slope(t, u_h, SETTLE, True, truth, 10.0, step, stop) < SLOPE_MIN


def test_the_frequency_is_fitted_with_the_waveform():
    # a tone fitted to the clipped motion can sit a per cent off; over a record of twenty
    # cycles that distorts the waveform, and the fit takes the frequency back
    beta, misfit, _, f = _noisy_fit("ofc_liquid", 2.0, 10.0, f_start=10.1)
    assert f == pytest.approx(10.0, rel=1e-3)
    assert abs(beta) == pytest.approx(2.0 * DEG, rel=0.015)
    assert misfit < 1.2


def test_slope_is_one_where_the_surface_follows():
    t, u_h, _, step, stop, truth = _bank_run("ofc_liquid", 1.0 * DEG, 5.0)
    assert slope(t, u_h, SETTLE, False, truth, 5.0, step, stop) == pytest.approx(1.0, abs=1e-9)


def test_waveform_fit_names_bad_arguments():
    t = np.arange(10) * DT
    with pytest.raises(ValueError, match="observed: need shape"):
        waveform_fit(t, t, 2, False, 1e-2, 5.0, 0.007, 0.5, np.zeros((7, 1)),
                     lambda d: d[:, None])
    with pytest.raises(ValueError, match="beta and f must be non-zero"):
        waveform_fit(t, t, 2, False, 0j, 5.0, 0.007, 0.5, np.zeros((8, 1)),
                     lambda d: d[:, None])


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
