"""The contract layer: topic names and vector layouts, units, the scenario schema, the lockstep
rules and the CDR row codec.

Pure Python on top of numpy arrays: no rclpy and no design numerics, so every other layer may
import it and it imports none of them.
"""
