"""Bad input everywhere: one line naming the file and field, exit status 2, nothing touched.

One test per row of the README's "What happens with bad input" table, in its order.  Most run
the command line in this process (``gra_sil.cli.main``) and read what the user would see on
stderr; ``run`` is refused before any ROS process starts, so those stay in the fast tier, and
an existing bag given to ``--bag`` must still be there afterwards.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gra_contract.scenario import load_scenario
from gra_plant.runtime import plant_models
from gra_sil.cli import main

SOURCE = "name: t\nduration: 1.0\nrate: 200\n"


def refused(capsys, argv, *needles, code=2) -> str:
    """Run the CLI; assert the status and one stderr line holding every needle; return it."""
    assert main([str(a) for a in argv]) == code
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err + captured.out
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def scenario_file(tmp_path):
    def write(text: str, name: str = "s.yaml"):
        path = tmp_path / name
        path.write_text(text)
        return path
    return write


@pytest.fixture
def old_bag(tmp_path):
    """A bag of an earlier run that a refused ``run --bag`` must leave alone."""
    path = tmp_path / "old.mcap"
    path.write_bytes(b"an earlier run")
    yield path
    assert path.read_bytes() == b"an earlier run", "a refused run touched the old bag"


@pytest.fixture(scope="module")
def model_arrays():
    nominal, _ = plant_models(load_scenario("normal"))
    return nominal.to_arrays()


# -- scenario files ----------------------------------------------------------------------------
def test_unknown_key(capsys, scenario_file, old_bag):
    path = scenario_file(SOURCE + "gusts: {kind: none}\n")
    refused(capsys, ["run", path, "--bag", old_bag], "s.yaml: gusts: unknown key (known: ")


def test_duplicate_key(capsys, scenario_file):
    path = scenario_file(SOURCE + "rate: 100\n")
    refused(capsys, ["simulate", path], "s.yaml: line 4: duplicate key 'rate' (first at line 3)")


def test_wrong_type(capsys, scenario_file):
    path = scenario_file(SOURCE + "seed: one\n")
    refused(capsys, ["simulate", path], "s.yaml: seed: must be an integer, got str 'one'")


def test_unit_of_the_wrong_dimension(capsys, scenario_file):
    path = scenario_file(SOURCE + "faults: [{surface: roa, kind: lip, start_time: 5deg}]\n")
    refused(capsys, ["simulate", path],
            "s.yaml: faults[0].start_time: '5deg' is an angle; expected a time (s, ms)")


def test_out_of_range_value(capsys, scenario_file, old_bag):
    path = scenario_file(SOURCE + "faults: [{surface: roa, kind: loe, value: 150%}]\n")
    refused(capsys, ["run", path, "--bag", old_bag],
            "s.yaml: faults[0] (loe on roa): value (LOE effectiveness l_i) must be within "
            "[0, 1], got 1.5")


def test_duration_and_rate_outside_their_bounds(capsys, scenario_file, old_bag):
    refused(capsys, ["simulate", scenario_file("name: t\nduration: 7200\n")],
            "s.yaml: duration: must be in (0, 3600] s, got 7200")
    refused(capsys, ["simulate", scenario_file("name: t\nrate: 2\n")],
            "s.yaml: rate: must be in [10, 5000] Hz, got 2")
    refused(capsys, ["simulate", "normal", "--duration", "1e9"],
            "duration: must be in (0, 3600] s, got 1e+09")
    refused(capsys, ["run", "normal", "--rate", "1e6", "--bag", old_bag],
            "rate: must be in [10, 5000] Hz, got 1e+06")


def test_rate_too_low_for_the_fastest_mode(capsys, old_bag):
    line = refused(capsys, ["run", "normal", "--rate", "100", "--bag", old_bag],
                   "normal.yaml: rate: 100 Hz is too low for the built-in aircraft model")
    assert "Nyquist frequency 50 Hz" in line and "use at least 153.8 Hz" in line


def test_fault_after_the_end_of_the_run(capsys, scenario_file):
    path = scenario_file(SOURCE + "faults: [{surface: roa, kind: lip, start_time: 1.0}]\n")
    refused(capsys, ["simulate", path], "s.yaml: faults[0].start_time: 1 s (lip on roa) is not "
            "before the end of the run (last step at t = 0.995 s of 1 s)")
    refused(capsys, ["simulate", "midflight", "--duration", "2"],
            "midflight.yaml: faults[0].start_time: 3 s (lip on roa) is not before the end")


def test_not_a_scenario_file(capsys, tmp_path):
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    refused(capsys, ["simulate", binary], "b.yaml: not a text file (binary data)")
    (tmp_path / "folder.yaml").mkdir()
    refused(capsys, ["simulate", tmp_path / "folder.yaml"], "folder.yaml: is a directory")
    refused(capsys, ["simulate", "nosuch"], "no scenario file 'nosuch' (bundled scenarios: [")
    refused(capsys, ["simulate", _write(tmp_path / "n.yaml", "name: [1\n")],
            "n.yaml: not valid YAML: line 2")


def _write(path, text):
    path.write_text(text)
    return path


# -- model files ---------------------------------------------------------------------------------
def test_model_of_the_wrong_shape(capsys, tmp_path, model_arrays):
    arrays = dict(model_arrays)
    arrays["B"] = arrays["B"][:, :2]
    np.savez(tmp_path / "shape.npz", **arrays)
    refused(capsys, ["model", "--matrices", tmp_path / "shape.npz"],
            "shape.npz: input_names has 3 entries but the matrices need 2")


def test_model_with_non_finite_entries(capsys, tmp_path, scenario_file, model_arrays):
    arrays = dict(model_arrays)
    arrays["A"] = arrays["A"].copy()
    arrays["A"][3, 4] = math.nan
    np.savez(tmp_path / "nan.npz", **arrays)
    path = scenario_file(SOURCE + "plant: {matrices: nan.npz}\n")
    refused(capsys, ["simulate", path], "nan.npz: matrix 'A' has 1 non-finite entries "
            "(first at [3, 4] = nan)")


def test_model_the_controllers_cannot_be_designed_on(capsys, tmp_path, scenario_file,
                                                    model_arrays, old_bag):
    arrays = dict(model_arrays)
    arrays["B"] = np.zeros_like(arrays["B"])  # no surface moves the aircraft
    np.savez(tmp_path / "inert.npz", **arrays)
    path = scenario_file(SOURCE + "plant: {matrices: inert.npz}\n")
    line = refused(capsys, ["run", path, "--bag", old_bag, "--controller", "sof"],
                   "s.yaml: the observer (Eqs. 7-13) cannot be designed for the model ",
                   "inert.npz at 200 Hz: ")
    assert "Riccati" in line


def test_model_file_that_is_a_folder_or_no_model_at_all(capsys, tmp_path):
    (tmp_path / "m.npz").mkdir()
    refused(capsys, ["model", "--matrices", tmp_path / "m.npz"],
            "m.npz: is a folder, not a model file (.npz or .mat)")
    (tmp_path / "t.npz").write_text("A = [1 2; 3 4]\n")
    refused(capsys, ["model", "--matrices", tmp_path / "t.npz"],
            "t.npz: not a readable .npz model file: it is not a zip archive")


# -- bags given to replay and play ---------------------------------------------------------------
@pytest.fixture(scope="module")
def good_bag(tmp_path_factory):
    from test_analysis_metrics import write_bag

    path, _ = write_bag(tmp_path_factory.mktemp("bags") / "lip-ftc.mcap", "ftc",
                        diagnostics=False, chunk_size=16 * 1024)
    return path


def test_empty_bag(capsys, tmp_path):
    (tmp_path / "e.mcap").write_bytes(b"")
    refused(capsys, ["replay", tmp_path / "e.mcap", "--out", tmp_path], "e.mcap is empty "
            "(0 bytes): not an MCAP bag nor a gra-sil .npz run")
    refused(capsys, ["play", tmp_path / "e.mcap"], "e.mcap is empty (0 bytes): not an MCAP")


def test_truncated_bag_is_analysed_and_flagged(capsys, tmp_path, good_bag):
    cut = tmp_path / "cut-lip-ftc.mcap"
    cut.write_bytes(good_bag.read_bytes()[: len(good_bag.read_bytes()) * 6 // 10])
    assert main(["replay", str(cut), "--out", str(tmp_path / "r"), "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "warning:" in err and "truncated bag: recovered" in err and "Traceback" not in err


def test_not_an_mcap_file(capsys, tmp_path):
    (tmp_path / "x.mcap").write_text("no bag\n")
    refused(capsys, ["replay", tmp_path / "x.mcap", "--out", tmp_path],
            "x.mcap: not an MCAP bag nor a gra-sil .npz run (it starts with b'no bag\\n')")


def test_another_programs_mcap(capsys, tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="another program")
        sid = w.register_schema("pose", "jsonschema", b"{}")
        cid = w.register_channel("/pose", "json", sid)
        w.add_message(cid, log_time=0, data=b'{"x": 1}', publish_time=0)
        w.finish()
    refused(capsys, ["replay", path, "--out", tmp_path], "has no /gra topics (topics found: "
            "/pose)")
    # play republishes CDR only: a JSON channel asked for by name is refused before ROS starts.
    refused(capsys, ["play", path, "--topics", "/pose"],
            "cannot play /pose (json): play republishes CDR payloads only")
    # Without --topics a non-CDR channel is skipped, saying so (here nothing is left to play).
    assert main(["play", str(path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["gra-sil play: warning: skipping topic(s) not encoded as CDR: /pose (json)",
                   "gra-sil play: error: other.mcap: no messages to play"]


def test_a_folder_and_a_rosbag2_folder(capsys, tmp_path, good_bag):
    plain = tmp_path / "plain"
    plain.mkdir()
    refused(capsys, ["replay", plain, "--out", tmp_path], "plain is a folder, not a bag or run "
            "file")
    ros2 = tmp_path / "rosbag2_run"
    ros2.mkdir()
    (ros2 / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (ros2 / "rosbag2_run_0.mcap").write_bytes(good_bag.read_bytes())
    refused(capsys, ["replay", ros2, "--out", tmp_path], "rosbag2_run is a rosbag2 folder",
            f"pass the bag inside it, {ros2 / 'rosbag2_run_0.mcap'}")
    refused(capsys, ["play", ros2], "is a rosbag2 folder, not a bag file")


def test_bag_with_repeated_steps_is_not_called_complete(capsys, tmp_path):
    path = _write_doubled_bag(tmp_path / "normal-ftc.mcap")
    code = main(["replay", str(path), "--out", str(tmp_path / "r"), "--no-figures",
                 "--accept-truncated"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "repeated steps: 200 of 400 rows of" in err and "two runs on one ROS domain" in err
    report = (tmp_path / "r" / "lip" / "report.md").read_text()
    assert "repeated steps" in report and "| complete |" not in report


def _write_doubled_bag(path, n: int = 200):
    """A bag in which every step was recorded twice, as when two runs share a domain."""
    from rclpy.serialization import serialize_message

    from gra_bag import FLOAT64_MULTIARRAY, BagWriter, scenario_metadata
    from gra_ros.messages import Packer
    from test_analysis_metrics import DT, scenario_dict, synthetic_arrays

    arrays = synthetic_arrays("ftc", "lip", n=n)
    packers = {key: Packer(fields) for key, (fields, _) in arrays.items()}
    with BagWriter(path) as bag:
        bag.add_metadata("gra_sil.scenario", scenario_metadata(scenario_dict("lip", n)))
        bag.add_metadata("gra_sil.run", {"controller": "ftc", "n_steps": str(n)})
        for i in range(n):
            for _run in range(2):
                for key, (_, values) in arrays.items():
                    bag.write(f"/gra/{key}", FLOAT64_MULTIARRAY,
                              serialize_message(packers[key].pack(values[i])),
                              int(round(i * DT * 1e9)))
    return path


# -- command-line flags --------------------------------------------------------------------------
def test_argparse_flags(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "normal", "--controller", "pid"])
    assert exc.value.code == 2
    assert "invalid choice: 'pid'" in capsys.readouterr().err


def test_checked_flags(capsys, tmp_path, old_bag, monkeypatch):
    refused(capsys, ["run", "normal", "--speed", "-1", "--bag", old_bag],
            "speed: must be >= 0 (0 = as fast as possible), got -1")
    refused(capsys, ["run", "normal", "--timeout", "0", "--bag", old_bag],
            "timeout: must be > 0 s, got 0")
    refused(capsys, ["run", "normal", "--bag", tmp_path], "is a folder; name the .mcap file")
    refused(capsys, ["run", "normal", "--domain", "0", "--bag", old_bag],
            "--domain: ROS domain id 0 is the shared default")
    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    refused(capsys, ["run", "normal", "--bag", old_bag],
            "ROS_DOMAIN_ID: ROS domain id must be an integer, got 'abc'")
    monkeypatch.delenv("ROS_DOMAIN_ID")
    refused(capsys, ["simulate", "normal", "--out", tmp_path / "missing" / "r.npz"],
            "--out: folder ", "missing' of ")
    refused(capsys, ["fault", "inject", "--surface", "roa", "--kind", "lip", "--at", "5deg"],
            "--at: '5deg' is an angle; expected a time (s, ms)")
    refused(capsys, ["fault", "clear", "--surface", "roa"], "which graph? pass --domain N")
    refused(capsys, ["play", tmp_path / "x.mcap", "--rate", "-1"],
            "--rate must be a finite number >= 0 (0: as fast as possible), got -1")
    refused(capsys, ["replay", tmp_path / "x.npz", "--band", "-1"],
            "--band: must be > 0 degrees, got -1")
    refused(capsys, ["model", "--export", tmp_path / "missing" / "m.npz"],
            "--export: folder ", "missing' of ")


@pytest.mark.parametrize(("argv", "needle"), [
    (["--jobs", "0"], "--jobs: must be >= 1, got 0"),
    (["--cases", "normal,nosuch"], "no scenario file 'nosuch'"),
    (["--controllers", "ftc,pid"], "--controllers: unknown ['pid']"),
], ids=["jobs", "cases", "controllers"])
def test_reproduce_refuses_a_bad_flag_before_its_header(capsys, tmp_path, argv, needle):
    bags = tmp_path / "bags"
    assert main(["reproduce", *argv, "--bags", str(bags), "--out", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "", "the header came before the refusal"
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gra-sil reproduce: error: "), captured.err
    assert needle in lines[0], lines[0]
    assert not bags.exists(), "a refused reproduce made its bag folder"


def test_simulate_out_folder_gets_a_named_file(capsys, tmp_path):
    assert main(["simulate", "normal", "--duration", "0.05", "--controller", "ol",
                 "--out", f"{tmp_path}/"]) == 0
    assert f"wrote {tmp_path / 'normal-ol.npz'}" in capsys.readouterr().out
    assert main(["simulate", "normal", "--duration", "0.05", "--controller", "ol",
                 "--out", str(tmp_path / "run")]) == 0
    assert f"wrote {tmp_path / 'run.npz'}" in capsys.readouterr().out
    assert (tmp_path / "run.npz").is_file()


def test_version(capsys):
    from gra_contract.version import software_version

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"gra-sil {software_version()}"


def test_ctrl_c_in_a_command_is_one_line_and_status_130(capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("gra_sil.loop.run", interrupted)
    refused(capsys, ["simulate", "normal"], "gra-sil simulate: interrupted", code=130)


def _mapped(pid: int, library: str) -> bool:
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@pytest.mark.parametrize("after_ms", [0, 10, 25, 50, 80])
def test_ctrl_c_while_gra_sil_imports_is_one_line_and_status_130(tmp_path, after_ms):
    """Ctrl-C in the first tenths of a second of ``gra-sil run``, while it imports.

    The signal goes ``after_ms`` after the process has loaded numpy's extension (the first
    import of the command line, about 0.05-0.1 s after the start), rather than at a fixed
    time: under load a fixed 0.05 s can still fall in the interpreter's own start-up (``site``
    and the ROS wheels' ``.pth`` file), before any code of gra-sil runs.  The bringup takes
    SIGINT over only after some 0.3 s of imports; until then the entry point answers.
    """
    script = Path(sys.executable).with_name("gra-sil")  # the console script, as a user runs it
    bag = tmp_path / "r.mcap"
    proc = subprocess.Popen([str(script), "run", "normal", "--duration", "0.5", "--quiet",
                             "--bag", str(bag)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 30
    while not _mapped(proc.pid, "_multiarray_umath") and proc.poll() is None:
        assert time.monotonic() < deadline, "gra-sil never loaded numpy"
        time.sleep(0.001)
    time.sleep(after_ms / 1e3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert "Traceback" not in err and proc.returncode == 130, (proc.returncode, err[-3000:])
    assert err.strip() == "gra-sil run: interrupted" and out == "", err
    assert not bag.with_suffix(".logs").exists(), "the run had started: signal sent too late"


# -- a domain in use -----------------------------------------------------------------------------
def test_explicit_domain_held_by_another_run_is_refused_naming_it(capsys, tmp_path, old_bag):
    from gra_ros.env import pick_domain_id

    lease = pick_domain_id()
    domain = int(lease)
    lease.release()
    # Another run: it holds the id's lock, as a ``gra-sil run`` on it does while it lasts.
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom gra_ros.env import claim_domain_id\n"
         f"lease = claim_domain_id({domain}, note='gra-sil run lip/ftc, bag bags/lip-ftc.mcap')"
         "\nprint('held', flush=True)\ntime.sleep(60)\n"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        line = refused(capsys, ["run", "normal", "--domain", domain, "--bag", old_bag],
                       f"ROS_DOMAIN_ID={domain} is in use by process {holder.pid} (gra-sil "
                       "run lip/ftc, bag bags/lip-ftc.mcap)")
        assert "choose another id" in line
    finally:
        holder.kill()
        holder.wait()


def test_a_live_bringup_found_on_an_explicit_domain_refuses_the_run(capsys, domain, old_bag):
    """A graph started by other means (not under this machine's locks) is found by discovery."""
    from gra_ros.client import ros_client

    with ros_client(int(domain), "gra_bringup") as other:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not other.node.get_node_names():
            other.spin_until(lambda: False, 0.1)
        refused(capsys, ["run", "normal", "--controller", "ol", "--domain", domain,
                         "--bag", old_bag],
                f"ROS_DOMAIN_ID={int(domain)} already has a live gra-sil graph")

