"""The on-disk design cache (gra_design.cache): same numbers as a fresh design, safe entries."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from aero_toy import build_toy
from gra_contract.scenario import load_scenario
from gra_design import cache
from gra_design.actuator import ActuatorParams
from gra_design.design_model import DesignModel, Servo
from gra_observer.uio import ObserverParams, design_observer

DT = 0.005


@pytest.fixture(scope="module")
def toy_dm():
    return DesignModel.from_model(build_toy(), servo=Servo.from_params(ActuatorParams()))


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("GRA_SIL_CACHE", str(root))
    return root


def _arrays_equal(a, b) -> bool:
    """Deep bit-for-bit equality of two design field values."""
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and a.tobytes() == b.tobytes())
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_arrays_equal(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_arrays_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


def test_loaded_design_is_the_fresh_one_bit_for_bit_and_read_only(toy_dm, cache_dir):
    fresh = design_observer(toy_dm, DT)
    files = list(cache_dir.glob("observer-*.npz"))
    assert len(files) == 1 and not list(cache_dir.glob(".*tmp"))  # renamed into place
    loaded = design_observer(toy_dm, DT)
    assert loaded is not fresh
    for f in dataclasses.fields(fresh):
        if f.name not in ("dm", "params"):
            assert _arrays_equal(getattr(fresh, f.name), getattr(loaded, f.name)), f.name
    assert type(loaded.matrices).__name__ == "ObserverMatrices"
    assert not loaded.Gamma_d.flags.writeable and not loaded.matrices.F.flags.writeable


def test_key_follows_the_content(toy_dm, cache_dir):
    design_observer(toy_dm, DT)
    design_observer(toy_dm, DT)  # hit: no new entry
    design_observer(toy_dm, 0.002)  # another rate
    design_observer(toy_dm, DT, ObserverParams(decay_margin=3.0))  # other parameters
    other = DesignModel.from_model(build_toy(), servo=Servo(2 * math.pi * 6.0))
    design_observer(other, DT)  # another servo, hence another design model
    assert len(list(cache_dir.glob("observer-*.npz"))) == 4
    # An equal design model built anew (as each node does from the models file) hits.
    twin = DesignModel.from_model(build_toy(), servo=Servo.from_params(ActuatorParams()))
    assert cache.model_fingerprint(twin) == cache.model_fingerprint(toy_dm)
    design_observer(twin, DT)
    assert len(list(cache_dir.glob("observer-*.npz"))) == 4
    base = cache.content_key("x", np.zeros(3), {"a": 1.0})
    assert base != cache.content_key("x", np.zeros(4), {"a": 1.0})
    assert base != cache.content_key("x", np.zeros(3), {"a": 1.0000000000000002})
    assert base != cache.content_key("x", np.zeros(3, dtype=np.float32), {"a": 1.0})
    assert cache.code_fingerprint(("gra_observer.uio",)) != cache.code_fingerprint(())


def test_the_key_follows_the_blas_threads(monkeypatch):
    """A design computed with another BLAS thread count rounds differently: never served."""
    keys = {}
    for threads in ("1", "2", None):
        if threads is None:
            monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
        else:
            monkeypatch.setenv("OPENBLAS_NUM_THREADS", threads)
        cache.code_fingerprint.cache_clear()
        keys[threads] = cache.code_fingerprint(("gra_observer.uio",))
    cache.code_fingerprint.cache_clear()
    assert len(set(keys.values())) == 3, keys
    assert "cpus=" in cache.blas_setting()


def _child(code: str) -> str:
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120, check=True)
    return out.stdout.strip().splitlines()[-1]


def test_the_key_says_the_threads_the_blas_really_runs():
    # the variable set after numpy is loaded leaves numpy's OpenBLAS at one thread per CPU:
    # the same variables, other numbers, so another key
    late = _child("import os, numpy\nos.environ['OPENBLAS_NUM_THREADS'] = '1'\n"
                  "from gra_design.cache import blas_setting\nprint(blas_setting())")
    early = _child("import os\nos.environ['OPENBLAS_NUM_THREADS'] = '1'\n"
                   "from gra_design.cache import blas_setting\nprint(blas_setting())")
    assert "OPENBLAS_NUM_THREADS=1|" in late and "OPENBLAS_NUM_THREADS=1|" in early
    counts = early.split("|")[1]
    assert counts and all(c.endswith("=1") for c in counts.split(","))  # numpy's and scipy's
    # on one CPU an unset variable means one thread too, and one key is then right
    assert (late != early) == ((os.cpu_count() or 1) > 1)


def test_the_command_sets_one_blas_thread_before_numpy_loads_it():
    counts = _child("import sys\nsys.argv = ['gra-sil', '--help']\n"
                    "from gra_sil import console\ntry:\n    console.main()\n"
                    "except SystemExit:\n    pass\n"
                    "from gra_design.cache import openblas_threads\nprint(openblas_threads())")
    assert counts and all(c.endswith("=1") for c in counts.split(",")), counts


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign", "empty"])
def test_a_bad_entry_is_ignored_and_rewritten(toy_dm, cache_dir, damage):
    fresh = design_observer(toy_dm, DT)
    (path,) = cache_dir.glob("observer-*.npz")
    data = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"not an npz file")
    elif damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        path.write_bytes(b"")
    else:  # another entry's contents under this name: its stored key does not match
        design_observer(toy_dm, 0.002)
        other = next(p for p in cache_dir.glob("observer-*.npz") if p != path)
        path.write_bytes(other.read_bytes())
    again = design_observer(toy_dm, DT)  # designed afresh (writable), and stored again
    assert _arrays_equal(again.Gamma_d, fresh.Gamma_d) and again.Gamma_d.flags.writeable
    reloaded = design_observer(toy_dm, DT)
    assert not reloaded.Gamma_d.flags.writeable  # the rewritten entry is read back
    assert _arrays_equal(reloaded.Gamma_d, fresh.Gamma_d)


def test_cache_off_and_unwritable(toy_dm, tmp_path, monkeypatch):
    for off in ("off", "0", "none"):
        monkeypatch.setenv("GRA_SIL_CACHE", off)
        assert cache.cache_root() is None
        assert design_observer(toy_dm, DT).Gamma_d.flags.writeable
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("GRA_SIL_CACHE", str(blocker / "cache"))  # cannot be created
    assert design_observer(toy_dm, DT).Gamma_d.flags.writeable  # designed, just not stored
    monkeypatch.delenv("GRA_SIL_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_root() == tmp_path / "xdg" / "gra-sil"


def test_store_leaves_no_partial_file(cache_dir):
    path = cache.store(cache_dir, "thing", "k" * 64, {"a": np.arange(3.0), "b": (1, 2.5, None)})
    assert path is not None and path.exists()
    assert sorted(p.name for p in cache_dir.iterdir()) == [path.name]
    value = cache.load(cache_dir, "thing", "k" * 64)
    assert value["b"] == (1, 2.5, None) and np.array_equal(value["a"], np.arange(3.0))
    assert cache.load(cache_dir, "thing", "j" * 64) is None


def test_runs_with_cached_designs_equal_fresh_runs(tmp_path, monkeypatch):
    """The whole loop, all three controllers: designs computed (and stored), then read from the
    cache, then without any cache -- the same arrays to the last bit."""
    from gra_plant.runtime import plant_models
    from gra_sil.loop import run

    sc = load_scenario("lip").with_overrides(duration=0.5)
    models = plant_models(sc)
    results = {}
    for label, env in (("cold", str(tmp_path / "c")), ("warm", str(tmp_path / "c")),
                       ("off", "off")):
        monkeypatch.setenv("GRA_SIL_CACHE", env)
        results[label] = {c: run(sc, c, models).arrays for c in ("ftc", "sof", "ol")}
    assert {p.name.split("-")[0] for p in (tmp_path / "c").glob("*.npz")} == {
        "observer", "reference", "ftc", "sof", "sofgain", "zoh", "faultresponse"}
    for label in ("warm", "off"):
        for ctrl, arrays in results[label].items():
            for key, arr in arrays.items():
                np.testing.assert_array_equal(arr, results["cold"][ctrl][key],
                                              err_msg=f"{label} {ctrl} {key}")
