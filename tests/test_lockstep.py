"""Lockstep bookkeeping: steps released in order, repeats and gaps counted, never silent."""

import numpy as np
import pytest

from gra_contract.lockstep import StepError, StepSync, check_step
from gra_contract.topics import SENSORS


def row(k, v=0.0):
    return np.array([k, k * 0.005, v])


def test_observer_style_offsets_release_in_order():
    sync = StepSync({"sensors": 0, "command": -1})
    # step 0 needs only sensors_0
    out = sync.offer("sensors", row(0))
    assert [k for k, _ in out] == [0]
    assert set(out[0][1]) == {"sensors"}
    # step 1 needs sensors_1 and command_0, in either order
    assert sync.offer("sensors", row(1)) == []
    out = sync.offer("command", row(0))
    assert [k for k, _ in out] == [1]
    assert int(out[0][1]["command"][0]) == 0 and int(out[0][1]["sensors"][0]) == 1
    assert (sync.repeated, sync.lost, sync.pending) == (0, 0, 0)


def test_repeated_rows_are_counted_and_ignored():
    sync = StepSync({"a": 0})
    sync.offer("a", row(0))
    assert sync.offer("a", row(0)) == []
    assert sync.repeated == 1


def test_gap_is_counted_and_does_not_stall():
    sync = StepSync({"a": 0, "b": 0})
    sync.offer("a", row(0))
    sync.offer("b", row(0))
    sync.offer("a", row(2))  # a skipped step 1
    assert sync.lost == 1
    sync.offer("b", row(1))
    out = sync.offer("b", row(2))
    assert [k for k, _ in out] == [2]
    assert sync.skipped == 1


def test_unknown_input_and_bad_offset():
    with pytest.raises(KeyError, match="unknown input 'x'"):
        StepSync({"a": 0}).offer("x", row(0))
    with pytest.raises(ValueError, match="offset"):
        StepSync({"a": 1})




def test_wrong_step_names_the_row_step_as_a_plain_number():
    # A row's step is a numpy float: quoted with :g, not as ``np.float64(4.5)``.
    with pytest.raises(StepError) as err:
        check_step(SENSORS, np.array([4.5, 0.0225, 0.0]), 4)
    assert str(err.value) == f"{SENSORS.name}: expected step 4, got 4.5"
