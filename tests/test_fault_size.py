"""The identified fault's size over its record (gra_observer.fault_size), on synthetic data."""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from gra_contract.topics import FAULT_KINDS
from gra_observer.fault_size import FaultRecord, FaultSizer, change_index, whitening

DT = 0.005
NU = 3
SIGMA = np.array([0.002, 0.004, 0.003])


class _Identity:
    """A ``d -> d_hat`` map that is the identity at every frequency."""

    def at(self, f: float) -> np.ndarray:
        return np.eye(NU, dtype=complex)


@dataclass
class _Fit:
    kind: int
    surface: int
    a: float = 0.0
    alpha: complex = 0j
    f: float = 0.0
    demand: float = -1.0


def _record(d: np.ndarray, ps: np.ndarray, rows: int = 800,
            noise: np.ndarray = SIGMA) -> FaultRecord:
    rec = FaultRecord(_Identity(), noise, rows, settle=30)
    for k in range(d.shape[0]):
        rec.push(np.concatenate([[k * DT], d[k], ps[k].ravel()]), np.zeros(NU))
    return rec


def test_change_index_is_where_the_gain_turns_positive():
    gain = np.concatenate([np.full(40, -1.0), np.full(60, 1.0)])
    assert change_index(gain) == 40


def test_loe_ignores_the_samples_before_the_onset():
    rng = np.random.default_rng(0)
    n, onset, a = 700, 300, -0.4
    u = np.sin(2 * math.pi * 1.3 * DT * np.arange(n)) * 0.05
    ps = np.zeros((n, NU, NU))
    ps[:, 1, 1] = u  # surface 1's filtered u_h on its own channel
    d = rng.normal(0.0, 1.0, (n, NU)) * SIGMA
    d[onset:, 1] += a * u[onset:]
    rec = _record(d, ps)
    est = rec.loe(1, -0.3, min_rows=100)
    assert est == pytest.approx(a, abs=0.01)
    # the whole record, onset included, would be pulled towards 0 by its healthy part
    whole = float(np.sum(d[:, 1] * u) / np.sum(u * u))
    assert abs(whole - a) > 0.1


#: The oscillation of the synthetic records: rows, onset row, amplitude, frequency, phase.
N_ROWS, ONSET, AMP, FREQ, PHASE = 700, 200, math.radians(0.8), 4.37, 0.6


def _noisy_tone(surface: int, seed: int,
                lower: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Times and ``d_hat`` rows: noise of deviations :data:`SIGMA` (or of covariance
    ``lower lower'``), and from :data:`ONSET` on the oscillation on ``surface``."""
    rng = np.random.default_rng(seed)
    t = DT * np.arange(N_ROWS)
    unit = rng.normal(0.0, 1.0, (N_ROWS, NU))
    d = unit * SIGMA if lower is None else unit @ lower.T
    d[ONSET:, surface] += AMP * np.sin(2 * math.pi * FREQ * t[ONSET:] + PHASE)
    return t, d


def test_oscillation_refines_frequency_and_amplitude_from_the_window_guess():
    n, amp, f, phase = N_ROWS, AMP, FREQ, PHASE
    _, d = _noisy_tone(2, seed=1)
    rec = _record(d, np.zeros((n, NU, NU)))
    alpha0 = amp * 0.8 * np.exp(1j * (phase - 0.5 * math.pi))
    out = rec.oscillation(2, False, alpha0, f * 1.01, 0.2, (0.9, 11.5), min_rows=100)
    assert out is not None
    alpha, f_hat, onset = out
    assert abs(onset - ONSET) <= 10  # the record's own onset, where rate_limit starts
    assert f_hat == pytest.approx(f, rel=0.003)
    assert abs(alpha) == pytest.approx(amp, rel=0.03)


def test_whitening_turns_the_noise_covariance_into_the_identity():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(NU, NU))
    cov = a @ a.T * 1e-5
    w = whitening(cov)
    assert np.allclose(w @ cov @ w.T, np.eye(NU), atol=1e-9)
    assert np.allclose(whitening(SIGMA), np.diag(1.0 / SIGMA))


@pytest.mark.parametrize("noise, needle", [
    (np.zeros((2, 3)), "shape"), (np.array([0.1, np.nan]), "finite"),
    (np.array([[1.0, 2.0], [2.0, 1.0]]), "not a covariance")])
def test_whitening_names_what_is_wrong_with_the_noise(noise, needle):
    with pytest.raises(ValueError, match=needle):
        whitening(noise)


def test_correlated_noise_is_weighted_by_its_covariance():
    """Channels 0 and 1 with noise correlated at -0.9, as roa's and ria's ``d_hat``: the
    amplitude on channel 1 from the covariance's weighting is nearly twice as close as from
    each channel's deviation (24 seeds)."""
    cov = np.diag(SIGMA) @ np.array([[1.0, -0.9, 0.0], [-0.9, 1.0, 0.0], [0.0, 0.0, 1.0]]) \
        @ np.diag(SIGMA)
    lower = np.linalg.cholesky(cov)
    errors = {"deviations": [], "covariance": []}
    for seed in range(24):
        _, d = _noisy_tone(1, seed, lower)
        alpha0 = AMP * np.exp(1j * (PHASE - 0.5 * math.pi))
        for how, noise in (("deviations", SIGMA), ("covariance", cov)):
            out = _record(d, np.zeros((N_ROWS, NU, NU)), noise=noise).oscillation(
                1, False, alpha0, FREQ, 0.2, (0.9, 11.5), min_rows=100)
            errors[how].append(abs(abs(out[0]) - AMP))
    assert np.median(errors["covariance"]) < 0.7 * np.median(errors["deviations"]), errors


def test_too_short_a_record_after_the_onset_keeps_the_window():
    n = 200
    u = np.full(n, 0.05)
    ps = np.zeros((n, NU, NU))
    ps[:, 0, 0] = u
    d = np.zeros((n, NU))
    d[150:, 0] = -0.5 * u[150:]
    assert _record(d, ps).loe(0, -0.5, min_rows=100) is None


def test_sizer_without_record_returns_the_window_estimate():
    params = SimpleNamespace(record=0.0, f_min=0.9, f_max=11.5, noise_dof=6.0, penalty=8.0,
                             misfit_max=2.2)
    sizer = FaultSizer(_Identity(), SIGMA, DT, params, 0.2)
    loe = _Fit(FAULT_KINDS["loe"], 0, a=-0.3)
    assert sizer.size(loe, 0.65).a == pytest.approx(-0.35)
    ofc = _Fit(FAULT_KINDS["ofc_liquid"], 1, alpha=0.01j, f=3.0)
    assert sizer.size(ofc, 1.0) == ofc


def test_bad_record_is_refused():
    with pytest.raises(ValueError, match="rows >= 2"):
        FaultRecord(_Identity(), SIGMA, 1, 0)


def test_sizer_refines_a_close_window_guess_and_keeps_a_far_one():
    # a window frequency 1 % off is refined over the record; one 3 % off turns the
    # prediction's phase by half a turn over the record, the change time found with it comes
    # too late for a record, and the window's estimate is kept rather than a worse one
    n, amp, f, phase = N_ROWS, AMP, FREQ, PHASE
    t, d = _noisy_tone(0, seed=2)
    params = SimpleNamespace(record=n * DT, f_min=0.9, f_max=11.5, noise_dof=6.0,
                             penalty=8.0, misfit_max=2.2)
    sizer = FaultSizer(_Identity(), SIGMA, DT, params, 0.2)
    for k in range(n):
        sizer.push(np.concatenate([[t[k]], d[k], np.zeros(NU * NU)]), np.zeros(NU))
    alpha = amp * np.exp(1j * (phase - 0.5 * math.pi))
    far = _Fit(FAULT_KINDS["ofc_liquid"], 0, alpha=alpha, f=f * 1.03)
    assert sizer.size(far, 1.0) == far
    close = _Fit(FAULT_KINDS["ofc_liquid"], 0, alpha=alpha, f=f * 1.01)
    for _ in range(2):  # the second evaluation seeks the onset with the first's estimate
        sized = sizer.size(close, 1.0)
        assert sized.f == pytest.approx(f, rel=0.003)
        assert abs(sized.alpha) == pytest.approx(amp, rel=0.03)
        assert sized.demand == abs(sized.alpha)  # no actuator limits given: the motion's
