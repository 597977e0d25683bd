"""Scenario files and unit parsing: the bundled cases load, bad input is refused by name."""

import math

import pytest

from gra_contract.scenario import ScenarioError, load_scenario, parse_scenario
from gra_contract.units import UnitError, parse_quantity

BASE = {"name": "t", "duration": 1.0, "rate": 200}


@pytest.mark.parametrize("name", ["normal", "loe", "lip", "ofc"])
def test_bundled_scenarios_load(name):
    s = load_scenario(name)
    assert s.name == name
    assert s.n_steps == 2000
    assert s.gust["kind"] == "one_minus_cosine"


def test_section5_fault_values_in_si():
    assert load_scenario("lip").faults[0].value == pytest.approx(math.radians(5))
    ofc = load_scenario("ofc").faults[0]
    assert (ofc.kind, ofc.frequency) == ("ofc_solid", 7.0)
    assert ofc.amplitude == pytest.approx(math.radians(2))
    assert load_scenario("loe").faults[0].value == 0.5


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        ({"rate": -5}, "rate"),
        ({"duration": 1.0025}, "whole number of steps"),
        ({"bogus": 1}, "bogus"),
        ({"faults": [{"surface": "flap", "kind": "lip"}]}, "faults[0].surface"),
        ({"faults": [{"surface": "roa", "kind": "stuck"}]}, "faults[0].kind"),
        ({"faults": [{"surface": "roa", "kind": "lip", "value": "5 furlongs"}]}, "furlongs"),
        ({"faults": [{"surface": "roa", "kind": "lip", "start_time": -1}]}, "start_time"),
        ({"noise": {"std": {"temperature": 1}}}, "noise.std.temperature"),
        ({"seed": 1.5}, "seed"),
        ({"gust": {"w0": 3}}, "gust"),
    ],
)
def test_bad_scenarios_are_refused_by_name(patch, needle):
    with pytest.raises(ScenarioError, match=None) as err:
        parse_scenario({**BASE, **patch})
    assert needle in str(err.value)


def test_noise_off_and_overrides():
    s = parse_scenario({**BASE, "noise": "off"})
    assert all(v == 0.0 for v in s.noise_std)
    s2 = s.with_overrides(rate=100.0)
    assert (s2.rate, s2.n_steps) == (100.0, 100)
    with pytest.raises(ScenarioError, match="rate"):
        s.with_overrides(rate=0.0)


def test_digest_is_content_based():
    a = parse_scenario(dict(BASE), source="<memory>")
    b = parse_scenario(dict(BASE), source="<memory>")
    c = parse_scenario({**BASE, "seed": 2})
    assert a.digest() == b.digest() != c.digest()


@pytest.mark.parametrize(
    ("text", "si"),
    [("5deg", math.radians(5)), ("80 deg/s", math.radians(80)), (0.1, 0.1), ("7Hz", 7.0),
     ("-2.5e-1rad", -0.25)],
)
def test_parse_quantity(text, si):
    assert parse_quantity(text) == pytest.approx(si)


@pytest.mark.parametrize("bad", ["five", "5 parsecs", float("nan"), True, None])
def test_parse_quantity_refuses(bad):
    with pytest.raises(UnitError):
        parse_quantity(bad)
