"""Cost of one contract row on the wire: the nodes' CDR codec against rclpy message objects.

Both paths turn a row of ``--width`` doubles with its layout label into the CDR bytes a
publisher sends, and those bytes back into a numpy row, in the same process and run:

* baseline, what the nodes used to do: ``Packer.pack`` (a ``Float64MultiArray``), then
  ``rclpy.serialization.serialize_message``; ``deserialize_message``, then ``unpack``;
* ``gra_contract.cdr.RowCodec.encode`` / ``decode``, what the nodes do now.

``serialize_message`` stands in for the conversion and serialisation ``Publisher.publish`` does
inside rclpy, and ``deserialize_message`` for what a non-raw subscription does before the
callback. Best of ``--repeat`` timings; prints microseconds per row and the ratio. Nothing is
asserted.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from gra_contract.cdr import RowCodec
from gra_contract.topics import HEADER
from gra_ros.messages import Packer, unpack
from table import emit


def _best(fn, n: int, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - start) / n)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=120, help="values per row (state: ~120)")
    ap.add_argument("--rows", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    args, _ = ap.parse_known_args()
    fields = HEADER + tuple(f"x{i}" for i in range(args.width - len(HEADER)))
    row = np.random.default_rng(1).normal(size=len(fields))
    packer, codec = Packer(fields), RowCodec(fields)
    wire = serialize_message(packer.pack(row))
    ours = codec.encode(row)
    assert np.array_equal(codec.decode(wire), row) and np.array_equal(unpack(
        deserialize_message(ours, Float64MultiArray))[1], row), "the two paths disagree"

    enc_base = _best(lambda: serialize_message(packer.pack(row)), args.rows, args.repeat)
    dec_base = _best(lambda: unpack(deserialize_message(wire, Float64MultiArray)), args.rows,
                     args.repeat)
    enc = _best(lambda: codec.encode(row), args.rows, args.repeat)
    dec = _best(lambda: codec.decode(ours), args.rows, args.repeat)
    print(f"row of {len(fields)} doubles, best of {args.repeat} x {args.rows} rows")
    for name, e, d in (("rclpy message objects", enc_base, dec_base),
                       ("gra_contract.cdr", enc, dec)):
        print(f"{name:22s}: encode {e * 1e6:6.2f} us  decode {d * 1e6:6.2f} us")
    print(f"speed-up (baseline / codec): encode {enc_base / enc:5.1f}x  decode "
          f"{dec_base / dec:5.1f}x  round trip {(enc_base + dec_base) / (enc + dec):5.1f}x")
    emit("row codec", "encode + decode of one row", (enc + dec) * 1e6, "us",
         "rclpy message objects", (enc_base + dec_base) * 1e6, higher_is_better=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
