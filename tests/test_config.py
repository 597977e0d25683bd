"""The config loader: one error class, one line naming the dotted key, per class of bad input."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import pytest

from gra_contract.config import ConfigError, load, load_yaml, setting, validate


class ToyError(ValueError):
    """A module's own error class, as ObserverError."""


@dataclass(frozen=True)
class Rates:
    alpha: tuple[float, float, float] = setting((2.0, 2.0, 2.0), ge=0.0, broadcast=True)
    rate: float = setting(10.0, dim="frequency", gt=0.0)
    u_ref: float = setting(math.radians(0.5), dim="angle", gt=0.0)


@dataclass(frozen=True)
class Toy:
    start_time: float = setting(0.0, dim="time", ge=0.0)
    lock: float = setting(0.0, dim="angle", ge=-0.5, le=0.5)
    gain: float = setting(1.0, gt=0.0)
    count: int = setting(3, ge=1)
    mode: str = setting("output", choices=("output", "none"))
    adapt: bool = True
    sensors: tuple[str, ...] = setting(("z",), choices=("z", "theta", "q"))
    std: Mapping[str, float] | None = setting(None, ge=0.0, keys=("z", "theta"))
    extra: dict[str, Any] = field(default_factory=dict)
    estimation: Rates = field(default_factory=Rates)
    cache_dir: str | None = None


@dataclass(frozen=True)
class Needs:
    name: str
    value: float = setting(dim=lambda done: "fraction" if done["name"] == "loe" else "angle")


@dataclass(frozen=True)
class Checked:
    max_rate: float = setting(1.0, dim="angular_rate", gt=0.0)

    def __post_init__(self) -> None:
        validate(self, error=ToyError)


def refused(mapping: Any, cls: type = Toy) -> str:
    with pytest.raises(ConfigError) as err:
        load(cls, mapping, "observer")
    text = str(err.value)
    assert "\n" not in text
    return text


def test_defaults_and_conversions():
    assert load(Toy, {}, "observer") == Toy()
    toy = load(Toy, {
        "start_time": "250 ms", "lock": "5deg", "gain": 2, "count": 4.0, "sensors": ["q", "z"],
        "std": {"z": 1}, "extra": {"any": [1, "x"]}, "cache_dir": None,
        "estimation": {"alpha": 3, "rate": "7Hz"},
    }, "observer")
    assert (toy.start_time, toy.lock, toy.gain, toy.count) == (0.25, 5 * math.pi / 180, 2.0, 4)
    assert isinstance(toy.gain, float) and isinstance(toy.count, int)
    assert toy.sensors == ("q", "z") and toy.std == {"z": 1.0}
    assert toy.estimation == Rates(alpha=(3.0, 3.0, 3.0), rate=7.0)
    assert load(Toy, {"estimation": Rates(rate=2.0)}).estimation.rate == 2.0


def test_unknown_key_lists_the_known_ones():
    text = refused({"gain": 1.0, "bogus": 1})
    assert text.startswith("observer.bogus: unknown key (known: start_time, lock, gain,")
    assert refused({"estimation": {"beta": 1}}).startswith(
        "observer.estimation.beta: unknown key (known: alpha, rate, u_ref)")
    assert refused({"std": {"q": 1}}) == "observer.std.q: unknown key (known: z, theta)"


def test_missing_required_key():
    assert refused({"value": 1}, Needs) == "observer.name: required key missing"


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({"gain": "2"}, "observer.gain: must be a number, got str '2'"),
        ({"gain": True}, "observer.gain: must be a number, got bool True"),
        ({"count": 1.5}, "observer.count: must be an integer, got 1.5"),
        ({"adapt": 1}, "observer.adapt: must be true or false, got 1"),
        ({"mode": 3}, "observer.mode: must be a string, got int 3"),
        ({"sensors": "z"}, "observer.sensors: must be a list, got str 'z'"),
        ({"estimation": 3}, "observer.estimation: must be a mapping, got int 3"),
        ({"estimation": {"alpha": [1, 2]}},
         "observer.estimation.alpha: must have 3 items, got 2: [1, 2]"),
        ({"std": [1]}, "observer.std: must be a mapping, got list [1]"),
        ({"gain": math.nan}, "observer.gain: must be finite, got nan"),
    ],
)
def test_wrong_type(mapping, message):
    assert refused(mapping) == message


def test_not_a_mapping():
    assert refused([1]) == "observer: must be a mapping, got list [1]"


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({"start_time": "5deg"}, "observer.start_time: '5deg' is an angle; expected a time "
                                 "(s, ms)"),
        ({"lock": "300ms"}, "observer.lock: '300ms' is a time; expected an angle (rad, deg)"),
        ({"estimation": {"rate": "5kN"}},
         "observer.estimation.rate: '5kN' is a force; expected a frequency (Hz)"),
        ({"gain": "5%"}, "observer.gain: must be a number, got str '5%'"),
    ],
)
def test_wrong_dimension(mapping, message):
    assert refused(mapping) == message


def test_dimension_depending_on_an_earlier_field():
    assert load(Needs, {"name": "loe", "value": "50%"}).value == 0.5
    assert load(Needs, {"name": "lip", "value": "2deg"}).value == 2 * math.pi / 180
    assert "'50%' is a fraction; expected an angle" in refused({"name": "lip", "value": "50%"},
                                                                Needs)


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({"start_time": -1}, "observer.start_time: must be >= 0 s, got -1"),
        ({"lock": "40deg"}, "observer.lock: must be in [-0.5, 0.5] rad, got '40deg'"),
        ({"gain": 0}, "observer.gain: must be > 0, got 0"),
        ({"count": 0}, "observer.count: must be >= 1, got 0"),
        ({"std": {"z": -1}}, "observer.std.z: must be >= 0, got -1"),
        ({"estimation": {"alpha": [1, -1, 1]}}, "observer.estimation.alpha[1]: must be >= 0, "
                                                 "got -1"),
        ({"mode": "exact"}, "observer.mode: must be one of ['output', 'none'], got 'exact'"),
        ({"sensors": ["z", "w"]}, "observer.sensors[1]: must be one of ['z', 'theta', 'q'], "
                                  "got 'w'"),
    ],
)
def test_out_of_range(mapping, message):
    assert refused(mapping) == message


def test_units_are_case_sensitive():
    assert "did you mean 'Hz'" in refused({"estimation": {"rate": "7hz"}})
    assert "did you mean 'deg'" in refused({"lock": "5DEG"})


def test_error_class_is_the_callers():
    with pytest.raises(ToyError, match=r"^actuator\.max_rate: must be > 0 rad/s, got -1$"):
        load(Checked, {"max_rate": -1}, "actuator", error=ToyError)
    with pytest.raises(ToyError, match="observer.estimation.rate"):
        load(Toy, {"estimation": {"rate": -1}}, "observer", error=ToyError)


def test_validate_checks_and_converts_direct_construction():
    assert Checked(max_rate="60 deg/s").max_rate == 60 * math.pi / 180
    with pytest.raises(ToyError, match="^max_rate: '60 deg' is an angle; expected an angular"):
        Checked(max_rate="60 deg")
    assert load(Checked, {"max_rate": "1 rad/s"}) == Checked(max_rate=1.0)


# -- YAML files ---------------------------------------------------------------------------------
def test_yaml_duplicate_key_names_file_and_lines(tmp_path):
    p = tmp_path / "a.yaml"
    p.write_text("wing:\n  span: 1\n  area: 2\n  span: 3\n")
    with pytest.raises(ConfigError) as err:
        load_yaml(p)
    assert str(err.value) == f"{p}: line 4: duplicate key 'span' (first at line 2)"


def test_yaml_merge_keys_and_yaml12_floats(tmp_path):
    p = tmp_path / "a.yaml"
    p.write_text("base: &b {x: 1, y: 2}\nitem:\n  <<: *b\n  x: 3\nei: 4.0e9\n")
    assert load_yaml(p) == {"base": {"x": 1, "y": 2}, "item": {"x": 3, "y": 2}, "ei": 4.0e9}


def test_yaml_file_errors_each_have_their_message(tmp_path):
    missing = tmp_path / "none.yaml"
    with pytest.raises(ConfigError, match=r"none\.yaml: no such scenario$"):
        load_yaml(missing, what="scenario")
    with pytest.raises(ConfigError, match="is a directory, not a scenario$"):
        load_yaml(tmp_path, what="scenario")
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\0\0")
    with pytest.raises(ConfigError, match=r"b\.yaml: not a text file \(binary data\)"):
        load_yaml(binary)
    bad = tmp_path / "c.yaml"
    bad.write_text("a: [1, 2\nb: 3\n")
    with pytest.raises(ConfigError, match=r"c\.yaml: not valid YAML: line \d+: ") as err:
        load_yaml(bad)
    assert "\n" not in str(err.value)
    with pytest.raises(ToyError, match="no such"):
        load_yaml(missing, error=ToyError)


def test_aircraft_file_errors_name_the_file_and_key(tmp_path):
    from gra_plant.config import ConfigError as PlantConfigError
    from gra_plant.config import default_config_path, load_aircraft_config

    assert PlantConfigError is ConfigError
    p = tmp_path / "ac.yaml"
    p.write_text(default_config_path().read_text() + "\nflight: {speed: 1}\n")
    with pytest.raises(ConfigError, match=r"ac\.yaml: line \d+: duplicate key 'flight' \(first at "
                                          r"line \d+\)$"):
        load_aircraft_config(p)
    p.write_text("- 1\n")
    with pytest.raises(ConfigError, match=r"ac\.yaml: <root>: must be a mapping, got list"):
        load_aircraft_config(p)
