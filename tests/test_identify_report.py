"""The identification study's report: rate-limited OFCs counted and judged against the
amplitude their surface really made (gra_sil.identify_report)."""

import math

from gra_sil.identify_report import markdown, summarise


def _ofc(index, amp_hat, rate_limited):
    return {"index": index, "surface": "roa", "kind": "ofc_liquid", "value": 0.0,
            "amplitude": math.radians(2.0), "frequency": 6.0, "onset": 2.0,
            "declared_surface": "roa", "declared_kind": "ofc_liquid", "t_detect": 2.5,
            "amplitude_hat": math.radians(amp_hat), "frequency_hat": 6.01,
            "amplitude_realised": math.radians(1.6), "rate_limited": rate_limited,
            "ever_declared": ["roa"], "kinds_after_onset": ["ofc_liquid"]}


def test_rate_limited_ofc_counted_and_judged_against_the_realised_amplitude():
    rows = [_ofc(0, 1.62, True), _ofc(1, 1.95, False), _ofc(2, 1.2, True)]
    (row,) = summarise(rows)["table"]
    assert row["met"] == 1  # only the one within 10 % of the commanded 2 deg
    assert row["rate_limited"] == 2
    assert row["rate_limited_met_realised"] == 1  # 1.62 of 1.6 deg; 1.2 is 25 % off
    assert "| 2 (1) |" in markdown(summarise(rows), 1.0)


def test_the_fault_amplitude_is_judged_and_a_hidden_one_is_counted():
    # the surface made 1.6 deg of the 2 deg asked: judged on the amplitude recovered through
    # the rate limit when there is one; -1 (not identifiable from the motion) never meets
    recovered, hidden, motion_only = _ofc(0, 1.62, True), _ofc(1, 1.62, True), _ofc(2, 1.62, True)
    recovered["amplitude_fault_hat"] = math.radians(2.05)
    hidden["amplitude_fault_hat"] = -1.0
    (row,) = summarise([recovered, hidden, motion_only])["table"]
    assert row["met"] == 1 and row["amplitude_hidden"] == 1
    assert row["amp_err_rel"]["worst"] > 0.18  # the study without the field: the motion's
    assert row["rate_limited_met_realised"] == 3
    assert "| 3 (3) | 1 |" in markdown(summarise([recovered, hidden, motion_only]), 1.0)
