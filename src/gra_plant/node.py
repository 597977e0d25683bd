"""Plant node: the aircraft with its gust, and the time master of the graph.

Lockstep (default): publish step k's sensors, loads, state, gust and ``/clock``; advance when
deflection_k arrives; repeat.  ``speed`` > 0 paces lockstep to that multiple of real time.
Realtime: step on a wall-clock timer at the fixed rate, from the arrival of deflection_0 (the
loop closed once); when deflection_k is late, hold the last deflection and count an overrun.

The plant also times the loop as the bench sees it, on ``/diagnostics``: the sensor-to-
deflection latency (from publishing sensors_k to receiving deflection_k: the whole chain of
observer, controller and fault node, in both modes) and, in realtime, the step-start jitter
(how late each timer tick ran against the ideal ``t0 + k dt``) and the timer periods skipped.
"""

from __future__ import annotations

import math
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from gra_contract.cdr import encode_clock
from gra_contract.timing import TimeHistogram
from gra_contract.topics import DEFLECTION, GUST, LOADS, NODES, READY_TOPIC, SENSORS, STATE
from gra_plant.runtime import PlantRuntime
from gra_ros.messages import DATA_QOS, LATCHED_READER_QOS
from gra_ros.node import GraNode, exit_now, run_node


class PlantNode(GraNode):
    def __init__(self) -> None:
        super().__init__("plant", {DEFLECTION.key: 0})
        self.declare_parameter("wait_for_bringup", False)
        plant = self.run_models()[1]
        self.runtime = PlantRuntime(self.scenario, plant)
        self.state_fields = STATE.columns(self.runtime.model.state_names)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", DATA_QOS)
        self.required = {n for n in NODES if n != "plant"}
        if self.record:
            self.required.add("recorder")
        if self.get_parameter("wait_for_bringup").value:
            self.required.add("bringup")
        self.ready: set[str] = set()
        self.create_subscription(String, READY_TOPIC, self._on_ready, LATCHED_READER_QOS)
        self.started = False
        self._wall0 = 0.0
        self._held = np.zeros(3)
        self._latest: dict[int, np.ndarray] = {}
        self.extra_status["overruns_held"] = "0"
        self._held_count = 0
        self.latency = TimeHistogram()
        self.jitter = TimeHistogram()
        self._skipped_periods = 0
        # (step, wall time) of the latest sensors sent, by step modulo the ring's length.
        self._sent: list[tuple[int, float]] = [(-1, 0.0)] * 256
        if self.clock_mode == "realtime":
            self.steps_on_input = False  # the step is the timer's work, timed and counted there
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self._timer = self.create_timer(self.scenario.dt, self._on_timer, clock=steady)
            self._timer.cancel()

    def _on_ready(self, msg: String) -> None:
        self.ready.add(msg.data)

    def tick(self) -> None:
        if self.started:
            return
        waiting = self.unmatched() + [
            f"ready from {n}" for n in sorted(self.required - self.ready)
        ]
        if waiting:
            self.log_waiting(waiting)
            return
        self.started = True
        self._wall0 = time.perf_counter()
        self.get_logger().info(
            f"all nodes ready: starting {self.scenario.name}, {self.scenario.n_steps} steps at "
            f"{self.scenario.rate:g} Hz, clock {self.clock_mode}"
        )
        self._publish_outputs()
        # Realtime: the timer's grid starts when deflection_0 arrives (on_step), not here.
        # Started here, it held the first one to four steps of most runs: deflection_0 was
        # handed to the plant 19 ms after the fault node sent it, with _1 to _3 (one run
        # instrumented); once the loop has closed once, it holds its period.

    def _publish_outputs(self) -> None:
        rt = self.runtime
        t = rt.time(rt.k)
        if self.clock_mode == "lockstep" and self.speed > 0:
            delay = self._wall0 + t / self.speed - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        if not self.context.ok():  # stopped (SIGTERM/SIGINT) meanwhile: nothing to publish to
            return
        rows = rt.outputs()
        # The sensors first: they start the next link of the chain, while this process sends
        # the rows only the recorder takes.
        self.publish(SENSORS, rows[SENSORS], SENSORS.columns())
        self._sent[rt.k % len(self._sent)] = (rt.k, time.perf_counter())
        self.clock_pub.publish(encode_clock(t))
        self.publish(LOADS, rows[LOADS], LOADS.columns())
        self.publish(STATE, rows[STATE], self.state_fields)
        self.publish(GUST, rows[GUST], GUST.columns())

    def on_step(self, step: int, rows: dict[str, np.ndarray]) -> None:
        sent_step, sent_at = self._sent[step % len(self._sent)]
        if sent_step == step:
            self.latency.add(time.perf_counter() - sent_at)
        row = rows[DEFLECTION.key]
        if self.clock_mode == "realtime":
            self._held = np.asarray(row[2:5], dtype=float)
            self._latest[step] = self._held
            if step == 0:  # the loop has closed once: the grid starts (tick)
                self._timer.reset()
                self._wall0 = time.perf_counter()  # the timer's grid starts at its reset
            return
        self.runtime.advance(row)
        if self.runtime.k < self.scenario.n_steps:
            self._publish_outputs()

    def _on_timer(self) -> None:
        if not self.context.ok():  # the timer fired as a signal shut the node down
            return
        rt = self.runtime
        start = time.perf_counter()
        self._time_tick(start)
        u = self._latest.pop(rt.k, None)
        if u is None:
            # The chain missed the deadline: hold the last applied deflection.
            self._held_count += 1
            self.stats.overruns += 1
            self.extra_status["overruns_held"] = str(self._held_count)
            u = self._held
        self._latest = {k: v for k, v in self._latest.items() if k > rt.k}
        rt.advance_held(u)
        self.sim_time = rt.time(rt.k - 1)
        if rt.k >= self.scenario.n_steps:
            self._timer.cancel()
        else:
            self._publish_outputs()
            self.stats.add(time.perf_counter() - start)
        self.step_done(rt.k - 1)

    def _time_tick(self, now: float) -> None:
        """Record how late this timer tick runs.  A tick later than a whole period means the
        timer skipped periods (rcl keeps to its grid): they are counted apart from the held
        overruns, since no deflection was held for them."""
        dt = self.scenario.dt
        late = now - (self._wall0 + (self.runtime.k + 1 + self._skipped_periods) * dt)
        if late >= dt:
            missed = math.floor(late / dt)
            self._skipped_periods += missed
            late -= missed * dt
        self.jitter.add(abs(late))

    def status(self) -> dict[str, str]:
        out = self.latency.summary_ms("latency")
        if self.clock_mode == "realtime":
            out.update(self.jitter.summary_ms("jitter"))
            out["periods_skipped"] = str(self._skipped_periods)
        return out


def main(argv: list[str] | None = None) -> int:
    return run_node(PlantNode, argv)


if __name__ == "__main__":
    exit_now(main())
