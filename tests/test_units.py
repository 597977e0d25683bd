"""Quantities with units: case-sensitive units, each of one dimension, checked against the field."""

import math

import pytest

from gra_contract.units import DIMENSIONS, UnitError, parse_quantity


@pytest.mark.parametrize(
    ("text", "dim", "si"),
    [
        ("5deg", "angle", math.radians(5)), ("-2.5e-1rad", "angle", -0.25),
        ("80 deg/s", "angular_rate", math.radians(80)), (0.1, "angle", 0.1), (3, "time", 3.0),
        ("7Hz", "frequency", 7.0), ("300ms", "time", 0.3), ("2 ft", "length", 0.6096),
        ("1.5 km", "length", 1500.0), ("36 km/h", "speed", 10.0), ("10 kn", "speed", 1852 / 360),
        ("5kN", "force", 5000.0), ("3 N·m", "moment", 3.0), ("2kNm", "moment", 2000.0),
        ("4 kN*m", "moment", 4000.0), ("1 g", "acceleration", 9.80665),
        ("50%", "fraction", 0.5), (0.5, "fraction", 0.5), ("0.25", None, 0.25), (2, None, 2.0),
    ],
)
def test_converts_to_si(text, dim, si):
    assert parse_quantity(text, "x", dim) == pytest.approx(si, rel=1e-12)


def test_degrees_convert_exactly_as_before():
    # Bit-identical to the previous parser: number * (pi / 180).
    assert parse_quantity("5deg", "x", "angle") == 5.0 * (math.pi / 180.0)


def test_a_plain_number_is_si_of_the_expected_dimension():
    assert parse_quantity(5, "faults[0].start_time", "time") == 5.0
    assert parse_quantity(5, "faults[0].value", "angle") == 5.0


@pytest.mark.parametrize(
    ("text", "dim", "message"),
    [
        ("5deg", "time", "faults[0].start_time: '5deg' is an angle; expected a time (s, ms)"),
        ("300ms", "angle", "faults[0].start_time: '300ms' is a time; expected an angle "
                           "(rad, deg)"),
        ("5kN", "speed", "faults[0].start_time: '5kN' is a force; expected a speed "
                         "(m/s, kn, km/h)"),
        ("5deg", None, "faults[0].start_time: '5deg' is an angle; expected a plain number"),
    ],
)
def test_wrong_dimension_is_refused_naming_field_text_and_units(text, dim, message):
    with pytest.raises(UnitError) as err:
        parse_quantity(text, "faults[0].start_time", dim)
    assert str(err.value) == message


def test_units_are_case_sensitive():
    # '5kN' is a force, not 5 knots; '5 kn' is a speed.
    assert parse_quantity("5 kn", "v", "speed") == pytest.approx(5 * 1852 / 3600)
    with pytest.raises(UnitError, match="'5kN' is a force"):
        parse_quantity("5kN", "v", "speed")
    # '3 nm' is not a newton-metre (nor anything else).
    with pytest.raises(UnitError, match=r"unknown unit 'nm' in '3 nm' \(units are "
                                        r"case-sensitive: did you mean 'Nm'\?\)"):
        parse_quantity("3 nm", "rbm", "moment")
    for text, near in (("7hz", "Hz"), ("5DEG", "deg"), ("2 M", "m")):
        with pytest.raises(UnitError, match=f"did you mean '{near}'"):
            parse_quantity(text, "x", "frequency")


@pytest.mark.parametrize(
    ("bad", "needle"),
    [("five", "cannot read 'five'"), ("5 parsecs", "unknown unit 'parsecs'"),
     (float("nan"), "finite"), (float("inf"), "finite"), (True, "got True"),
     (None, "got None"), ([5], "got [5]")],
)
def test_refuses_non_quantities(bad, needle):
    with pytest.raises(UnitError, match="^v: ") as err:
        parse_quantity(bad, "v", "length")
    assert needle in str(err.value)


def test_unknown_dimension_is_a_programming_error():
    with pytest.raises(ValueError, match="unknown dimension 'time_s'"):
        parse_quantity(1.0, "x", "time_s")


def test_no_unit_belongs_to_two_dimensions():
    units = [u for d in DIMENSIONS.values() for u in d.units]
    assert len(units) == len(set(units))
