"""``gra-sil replay`` on bad input: one clear line, a non-zero exit status, no traceback."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys

import pytest

from gra_analysis.cli import add_play_parser, add_replay_parser, main
from gra_analysis.replay import EXIT_TRUNCATED, EXIT_UNREADABLE
from test_analysis_metrics import N, write_bag, write_npz


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "gra_analysis.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=120, cwd=cwd)


@pytest.fixture(scope="module")
def truncated_bag(tmp_path_factory):
    """A bag cut at 60 % of its bytes, as a crash would leave it (small chunks)."""
    d = tmp_path_factory.mktemp("trunc")
    full, _ = write_bag(d / "normal-ftc.mcap", "ftc", scenario="normal", diagnostics=False,
                        chunk_size=16 * 1024)
    data = full.read_bytes()
    cut = d / "cut-normal-ftc.mcap"
    cut.write_bytes(data[: int(0.6 * len(data))])
    return cut


def test_non_mcap_file_is_one_line_error_with_status_2(tmp_path):
    junk = tmp_path / "notes.mcap"
    junk.write_text("this is not a bag\n")
    proc = _cli("replay", junk, "--out", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == EXIT_UNREADABLE == 2
    assert "Traceback" not in proc.stderr + proc.stdout
    errors = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(errors) == 1
    assert re.match(r"gra-sil replay: error: .*notes\.mcap.*not an MCAP bag", errors[0])


def test_truncated_bag_is_analysed_with_recovered_counts_and_status_1(truncated_bag, tmp_path):
    proc = _cli("replay", truncated_bag, "--out", tmp_path / "out", "--no-figures",
                cwd=tmp_path)
    assert "Traceback" not in proc.stderr + proc.stdout
    assert proc.returncode == EXIT_TRUNCATED == 1
    # "recovered N of M messages, K of 800 steps on every data topic"
    m = re.search(r"truncated bag: recovered ([\d,]+) of ([\d,]+) messages, ([\d,]+) of "
                  rf"{N:,} steps", proc.stderr)
    assert m, proc.stderr
    recovered, expected, steps = (int(g.replace(",", "")) for g in m.groups())
    # 11 stepped topics (10 data + /clock) of N steps each were written.
    assert expected == 11 * N
    assert 0 < recovered < expected and 0 < steps < N
    report = (tmp_path / "out" / "normal" / "report.md").read_text()
    assert "truncated bag: recovered" in report and "| metric | unit | FTC |" in report
    again = _cli("replay", truncated_bag, "--out", tmp_path / "out2", "--no-figures",
                 "--accept-truncated", cwd=tmp_path)
    assert again.returncode == 0


@pytest.mark.parametrize("kind", ["empty", "missing", "no_gra_topics", "zip_not_run"])
def test_other_unreadable_inputs(tmp_path, capsys, kind):
    path = tmp_path / f"{kind}.mcap"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "no_gra_topics":
        from rclpy.serialization import serialize_message
        from rosgraph_msgs.msg import Clock

        from gra_bag import BagWriter

        with BagWriter(path) as bag:
            bag.write("/clock", "rosgraph_msgs/msg/Clock", serialize_message(Clock()), 0)
    elif kind == "zip_not_run":
        import numpy as np

        path = tmp_path / "other.npz"
        np.savez(path, a=np.zeros(3))
    code = main(["replay", str(path), "--out", str(tmp_path / "out"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == EXIT_UNREADABLE
    expected = {"empty": "not an MCAP bag", "missing": "does not exist",
                "no_gra_topics": "no /gra topics", "zip_not_run": "no gra-sil topics"}[kind]
    assert expected in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if line.strip()]) == 1


def test_one_bad_file_among_good_ones_still_reports_the_good(tmp_path, capsys):
    good, _ = write_npz(tmp_path / "lip-ftc.npz", "ftc")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 64)
    code = main(["replay", str(good), str(bad), "--out", str(tmp_path / "out"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == EXIT_UNREADABLE
    assert "bad.mcap" in err and "left out" in err
    assert (tmp_path / "out" / "lip" / "report.md").is_file()
    assert "bad.mcap" in (tmp_path / "out" / "index.md").read_text()


def test_parsers_register_on_a_host_cli():
    parser = argparse.ArgumentParser(prog="gra-sil")
    sub = parser.add_subparsers(dest="command", required=True)
    add_replay_parser(sub)
    add_play_parser(sub)
    args = parser.parse_args(["replay", "a.mcap", "b.npz"])
    assert args.files == ["a.mcap", "b.npz"] and args.out == "reports" and callable(args.func)
    args = parser.parse_args(["play", "x.mcap", "--rate", "0", "--topics", "/clock",
                              "--start", "1.5", "--domain", "150", "--wait-for", "2"])
    assert (args.rate, args.topics, args.start, args.domain, args.wait_for) == (
        0.0, ["/clock"], 1.5, 150, 2)


def test_figures_drawn_ahead_are_used_by_the_replay_not_drawn_again(tmp_path):
    from gra_analysis.replay import draw_figures, replay

    runs = [write_npz(tmp_path / f"lip-{c}.npz", c)[0] for c in ("ftc", "sof")]
    drawn = draw_figures(runs, tmp_path / "out")
    assert set(drawn) == {"lip"}
    pngs = sorted((tmp_path / "out" / "lip").glob("*.png"))
    assert pngs and sorted(drawn["lip"].values()) == pngs
    stamps = {p: p.stat().st_mtime_ns for p in pngs}
    summary = replay(runs, tmp_path / "out", drawn=drawn, echo=lambda _line: None)
    assert summary.comparisons["lip"].figures == drawn["lip"]
    assert {p: p.stat().st_mtime_ns for p in pngs} == stamps
    report = (tmp_path / "out" / "lip" / "report.md").read_text()
    assert all(p.name in report for p in pngs)
