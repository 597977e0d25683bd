"""Decode speed of the project's bag reader against mcap_ros2's decoder, on the same bag.

A bag of ``--messages`` ``std_msgs/msg/Float64MultiArray`` rows of ``--width`` doubles (with
self-describing layout labels, as the nodes publish them) is written with
:class:`gra_bag.BagWriter`.  Then, in the same process and run:

* ``gra_bag.read_bag`` decodes every message into per-topic arrays;
* ``mcap_ros2`` (``mcap.reader.make_reader`` with ``mcap_ros2.decoder.DecoderFactory``) decodes
  every message into a message object, whose ``data`` is then read.

Each is timed ``--repeat`` times (best time kept: the least disturbed by other load on the
machine); both rates in messages per second and their ratio are printed. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message

from gra_bag import FLOAT64_MULTIARRAY, BagWriter, read_bag
from gra_ros.messages import Packer
from table import emit

TOPICS = ("/gra/plant/sensors", "/gra/plant/state", "/gra/observer/faults", "/gra/plant/loads")


def write_bag(path: Path, messages: int, width: int, seed: int = 11) -> None:
    """``messages`` rows spread over four topics, step after step, like a recorded run."""
    rng = np.random.default_rng(seed)
    fields = ("k", "t") + tuple(f"x{i}" for i in range(width - 2))
    template = serialize_message(Packer(fields).pack(np.zeros(width)))
    head = template[: len(template) - 8 * width]  # the values are the last 8*width bytes
    values = rng.normal(size=(messages, width))
    steps = np.arange(messages) // len(TOPICS)
    values[:, 0] = steps
    values[:, 1] = steps * 0.005
    with BagWriter(path) as bag:
        for i in range(messages):
            ns = int(steps[i]) * 5_000_000
            bag.write(TOPICS[i % len(TOPICS)], FLOAT64_MULTIARRAY,
                      head + values[i].astype("<f8").tobytes(), ns)


def decode_project(path: Path) -> int:
    bag = read_bag(path)
    return sum(a.data.shape[0] for a in bag.arrays.values())


def decode_mcap_ros2(path: Path) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    count = 0
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages():
            count += len(msg.data) > 0
    return count


def best_time(fn, path: Path, repeat: int) -> tuple[float, int]:
    best, count = float("inf"), 0
    for _ in range(repeat):
        start = time.perf_counter()
        count = fn(path)
        best = min(best, time.perf_counter() - start)
    return best, count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=200_000)
    parser.add_argument("--width", type=int, default=20, help="doubles per message (k, t incl.)")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)
    if args.messages < 1 or args.width < 2 or args.repeat < 1:
        parser.error("need --messages >= 1, --width >= 2, --repeat >= 1")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "decode.mcap"
        start = time.perf_counter()
        write_bag(path, args.messages, args.width)
        size = path.stat().st_size
        print(f"bag: {args.messages:,} Float64MultiArray messages of {args.width} doubles, "
              f"{size / 2**20:.1f} MiB, written in {time.perf_counter() - start:.2f} s")
        t_proj, n_proj = best_time(decode_project, path, args.repeat)
        t_ref, n_ref = best_time(decode_mcap_ros2, path, args.repeat)
    if n_proj != args.messages or n_ref != args.messages:
        print(f"error: decoded {n_proj} (project) and {n_ref} (mcap_ros2) of {args.messages}",
              file=sys.stderr)
        return 1
    r_proj, r_ref = n_proj / t_proj, n_ref / t_ref
    print(f"gra_bag.read_bag     : {r_proj:12,.0f} msg/s  ({t_proj:.3f} s, best of "
          f"{args.repeat})")
    print(f"mcap_ros2 decoder       : {r_ref:12,.0f} msg/s  ({t_ref:.3f} s, best of "
          f"{args.repeat})")
    print(f"ratio project / mcap_ros2: {r_proj / r_ref:.1f}x")
    emit("bag decode", "gra_bag.read_bag", r_proj, "msg/s", "mcap_ros2 decoder", r_ref)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
