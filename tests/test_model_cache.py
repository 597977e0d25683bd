"""The built-in builder's models from the design cache: the built model to the bit, without
importing scipy once cached."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from gra_plant.builder import build_model
from gra_plant.config import load_aircraft_config
from gra_plant.model_cache import cached_build


def _assert_same(a, b) -> None:
    for k in ("A", "B", "Bg", "C", "Dg"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    for k in ("state_names", "input_names", "output_names", "state_units", "input_units",
              "output_units"):
        assert getattr(a, k) == getattr(b, k), k
    assert a.meta == b.meta


def test_cached_model_is_the_built_one_to_the_bit(tmp_path, monkeypatch):
    monkeypatch.setenv("GRA_SIL_CACHE", str(tmp_path))
    cfg = load_aircraft_config(None)
    built = build_model(cfg, perturb={"stiffness": 0.05})
    first = cached_build(cfg, {"stiffness": 0.05})  # a miss: built and stored
    assert list(tmp_path.glob("plantmodel-*.npz"))
    again = cached_build(cfg, {"stiffness": 0.05})  # a hit
    _assert_same(built, first)
    _assert_same(built, again)
    # Another perturbation is another entry, not the stored one.
    assert not np.array_equal(cached_build(cfg).A, again.A)


def test_a_cached_model_needs_no_scipy(tmp_path):
    code = ("import sys; from gra_plant.config import load_aircraft_config; "
            "from gra_plant.model_cache import cached_build; "
            "cached_build(load_aircraft_config(None)); print('scipy' in sys.modules)")
    env = {**os.environ, "GRA_SIL_CACHE": str(tmp_path)}
    outs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True).stdout.strip() for _ in range(2)]
    assert outs == ["True", "False"], outs  # built (scipy) the first time, loaded the second
