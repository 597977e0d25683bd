"""When the recorder's drain after a stop is over (:func:`gra_recorder.node.drain_over`).

The CI run of 2f28929 lost the last 77 of 400 sensor rows of one of eight graphs run at once,
under a bag that said "finished": its recorder, far behind, ended the drain after 0.02 s of
quiet.  A finished run now drains until every data row is in, or its writers fall silent.
"""

from __future__ import annotations

import pytest

from gra_recorder.node import (
    DRAIN_MAX_S,
    DRAIN_QUIET_S,
    FINISHED_QUIET_S,
    LATE_MAX_S,
    LATE_QUIET_S,
    NOTICE_WAIT_S,
    drain_over,
)
from gra_sil.supervisor import RECORDER_CLOSE_S

FINISHED = {"reason": "finished", "node": "graph", "detail": "all 400 steps done"}
FAILED = {"reason": "node-failed", "node": "plant", "detail": "exit status 1"}


def test_a_finished_run_with_every_row_ends_after_a_short_quiet():
    assert not drain_over(0.01, FINISHED_QUIET_S / 2, FINISHED, 0)
    assert drain_over(0.03, FINISHED_QUIET_S, FINISHED, 0)


def test_a_finished_run_missing_rows_waits_past_the_usual_limits_while_rows_come():
    # far past the quiet and the limit that end every other drain
    assert not drain_over(DRAIN_MAX_S * 4, DRAIN_QUIET_S * 5, FINISHED, 77)
    assert not drain_over(LATE_MAX_S - 0.1, LATE_QUIET_S - 0.1, FINISHED, 1)
    # until its writers fall silent, or at the latest, before the bringup stops waiting
    assert drain_over(2.0, LATE_QUIET_S, FINISHED, 77)
    assert drain_over(LATE_MAX_S, 0.0, FINISHED, 77)
    assert LATE_MAX_S + 1.0 < RECORDER_CLOSE_S


@pytest.mark.parametrize(("end", "expect_notice"), [(FAILED, True), (None, False)])
def test_any_other_end_keeps_the_short_drain(end, expect_notice):
    # (None, False): the bringup is gone, no notice is expected
    assert not drain_over(0.05, DRAIN_QUIET_S / 2, end, 77, expect_notice)
    assert drain_over(0.2, DRAIN_QUIET_S, end, 77, expect_notice)
    assert drain_over(DRAIN_MAX_S, 0.0, end, 77, expect_notice)


def test_without_the_notice_it_is_awaited_first():
    assert not drain_over(NOTICE_WAIT_S / 2, DRAIN_QUIET_S * 2, None, 0)
    assert drain_over(NOTICE_WAIT_S, DRAIN_QUIET_S, None, 0)
