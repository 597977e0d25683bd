"""Scenario files: the bundled cases load, bad input is refused by name (units: test_units)."""

import math

import pytest

from gra_contract.scenario import ScenarioError, load_scenario, parse_scenario
from gra_contract.topics import SENSOR_FIELDS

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
        ({"rate": 5}, "rate: must be in [10, 5000] Hz"),
        ({"duration": 7200}, "duration: must be in (0, 3600] s"),
        ({"duration": "5deg"}, "duration: '5deg' is an angle; expected a time"),
        ({"faults": [{"surface": "roa", "kind": "lip", "start_time": "5deg"}]},
         "faults[0].start_time: '5deg' is an angle; expected a time (s, ms)"),
        ({"faults": [{"surface": "roa", "kind": "lip", "value": "300ms"}]},
         "faults[0].value: '300ms' is a time; expected an angle"),
        ({"faults": [{"surface": "roa", "kind": "loe", "value": "5deg"}]},
         "faults[0].value: '5deg' is an angle; expected a fraction"),
        ({"faults": [{"surface": "roa", "kind": "ofc_solid", "amplitude": -0.1}]},
         "faults[0].amplitude"),
        ({"noise": {"std": {"q": "1deg"}}}, "noise.std.q: '1deg' is an angle; expected an "
         "angular rate"),
        ({"reference": {"theta_r": "2 m"}}, "reference.theta_r"),
        ({"plant": {"perturb": {"stiffness": "5 kN"}}}, "plant.perturb.stiffness"),
        ({"name": "  "}, "name"),
    ],
)
def test_bad_scenarios_are_refused_by_name(patch, needle):
    with pytest.raises(ScenarioError, match=None) as err:
        parse_scenario({**BASE, **patch})
    assert needle in str(err.value)


def test_units_in_a_scenario_are_converted_by_dimension():
    s = parse_scenario({
        **BASE, "duration": "500ms", "reference": {"theta_r": "1deg"},
        "noise": {"std": {"q": "0.1 deg/s", "z": "2 ft"}, "scale": "50%"},
        "plant": {"perturb": {"stiffness": "5%"}},
        "faults": [{"surface": "roa", "kind": "loe", "value": "50%", "start_time": "250 ms"}],
    })
    assert s.duration == 0.5 and s.theta_r == math.radians(1)
    noise = dict(zip(SENSOR_FIELDS, s.noise_std, strict=True))
    assert noise["q"] == 0.1 * math.pi / 180 * 0.5 and noise["z"] == 2 * 0.3048 * 0.5
    assert s.perturb == {"stiffness": 0.05}
    assert (s.faults[0].value, s.faults[0].start_time) == (0.5, 0.25)


def test_scenario_file_errors_name_the_file(tmp_path):
    p = tmp_path / "dup.yaml"
    p.write_text("name: a\nrate: 100\nrate: 200\n")
    with pytest.raises(ScenarioError, match=r"dup\.yaml: line 3: duplicate key 'rate' \(first at "
                                            r"line 2\)"):
        load_scenario(p)
    p.write_text("name: a\nfaults: [{surface: roa, kind: lip, start_time: 5deg}]\n")
    with pytest.raises(ScenarioError, match=r"dup\.yaml: faults\[0\]\.start_time: '5deg' is an "
                                            r"angle"):
        load_scenario(p)


def test_noise_off_and_overrides():
    s = parse_scenario({**BASE, "noise": "off"})
    assert all(v == 0.0 for v in s.noise_std)
    s2 = s.with_overrides(rate=100.0)
    assert (s2.rate, s2.n_steps) == (100.0, 100)
    with pytest.raises(ScenarioError, match="rate"):
        s.with_overrides(rate=0.0)
    with pytest.raises(ScenarioError, match="duration"):
        s.with_overrides(duration=1e5)


def test_digest_is_content_based():
    a = parse_scenario(dict(BASE), source="<memory>")
    b = parse_scenario(dict(BASE), source="<memory>")
    c = parse_scenario({**BASE, "seed": 2})
    assert a.digest() == b.digest() != c.digest()


def test_a_fault_that_would_never_act_is_refused_naming_it():
    late = {"surface": "ria", "kind": "lip", "start_time": 0.9951}
    with pytest.raises(ScenarioError, match=r"faults\[1\]\.start_time: 0.9951 s \(lip on ria\) "
                                            r"is not before the end of the run \(last step at "
                                            r"t = 0.995 s of 1 s\)"):
        parse_scenario({**BASE, "faults": [{"surface": "roa", "kind": "none"}, late]})
    ok = parse_scenario({**BASE, "faults": [{**late, "start_time": 0.995}]})
    with pytest.raises(ScenarioError, match=r"midflight\.yaml: faults\[0\]\.start_time: 3 s"):
        load_scenario("midflight").with_overrides(duration=3.0)
    assert ok.with_overrides(rate=400).n_steps == 400


def test_names_become_safe_file_stems_and_folders_are_not_missing_files(tmp_path):
    from gra_contract.scenario import file_stem

    assert parse_scenario({**BASE, "name": "../../x"}).file_stem == "x"
    assert file_stem("LIP roa 5°/ftc") == "LIP_roa_5__ftc"
    assert file_stem("...") == "scenario" and len(file_stem("a" * 1000)) == 120
    (tmp_path / "folder.yaml").mkdir()
    with pytest.raises(ScenarioError, match=r"folder\.yaml: is a directory, not a scenario"):
        load_scenario(tmp_path / "folder.yaml")
