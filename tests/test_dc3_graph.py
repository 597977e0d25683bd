"""The DC-3 (models/dc3.yaml) open loop through the real node graph, and its bag replayed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gra_bag import read_bag
from gra_contract.scenario import load_scenario
from gra_contract.topics import LOADS, TOPICS
from gra_sil.loop import run as run_loop
from graphrun import assert_rows_equal, run_graph

# A cold design cache adds the DLM build (see tests/test_dc3.py).
pytestmark = [pytest.mark.graph, pytest.mark.timeout(600)]

SCENARIO = Path(__file__).resolve().parents[1] / "models" / "scenarios" / "dc3_gust.yaml"


def test_dc3_runs_open_loop_through_the_graph_and_its_bag_replays(tmp_path):
    bag_path = tmp_path / "dc3-ol.mcap"
    code, _out, err = run_graph(str(SCENARIO), "ol", bag_path, "--duration", "1.5")
    assert code == 0, err[-3000:]
    bag = read_bag(bag_path)
    sc = load_scenario(SCENARIO).with_overrides(duration=1.5)
    loop = run_loop(sc, "ol")
    for topic in TOPICS:
        assert_rows_equal(bag.arrays[topic.name].data, loop.arrays[topic.key],
                          f"dc3 {topic.key}", rel=1e-12)
    rbm = bag.arrays[LOADS.name].column("rbm")
    # the gust (t_start 0.5 s) reaches the wing about 0.1 s later and raises the root moment
    t = bag.arrays[LOADS.name].column("t")
    assert np.abs(rbm[t < 0.55]).max() < 0.01 * rbm.max()
    assert rbm.max() > 2e5
    assert "plant_model.npz" in bag.attachments
