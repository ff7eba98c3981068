"""
The node's wake timer: a one-shot timer that fires once a burst of changes has settled.

The first change of a burst arms it for ``plan_quiet_period`` (later changes of the burst
do not: a storm would re-arm it thousands of times); when it fires it asks how long the
last change has been quiet and waits again if that is too recent. It runs on the node's
clock, as the World's coalescing does, so it follows ``use_sim_time``.
"""
import threading
from typing import Callable

from rclpy.exceptions import InvalidHandle

# Shortest period (s): with plan_quiet_period 0 a change wakes the planner this soon (the
# timer is one-shot, so a short period costs one firing, not a busy loop).
MIN_WAKE_PERIOD = 0.0001
# When the planner is held (a ~/replan planning), look again this much later (s).
BUSY_RETRY = 0.005


class WakeTimer:
    """Fire ``step`` once ``quiet_left_s()`` is over; ``step`` returns False when held."""

    def __init__(self, node, quiet_left_s: Callable[[], float], step: Callable[[], bool],
                 callback_group):
        self._node = node
        self._quiet_left_s = quiet_left_s
        self._step = step
        # Arming (input threads) and firing (the planning thread) take turns.
        self._lock = threading.Lock()
        self._timer = node.create_timer(MIN_WAKE_PERIOD, self._fire,
                                        callback_group=callback_group, autostart=False)

    def arm_for_burst(self, seconds: float) -> None:
        """Fire ``seconds`` from now, unless already armed (by an earlier change)."""
        with self._lock:
            self._arm(seconds, only_if_idle=True)

    def _arm(self, seconds: float, only_if_idle: bool = False) -> None:
        timer = self._timer
        try:
            if only_if_idle and not timer.is_canceled():
                return
            timer.timer_period_ns = int(round(1e9 * max(seconds, MIN_WAKE_PERIOD)))
            timer.reset()
        except InvalidHandle:  # the node is being destroyed: nothing more to plan
            return
        executor = self._node.executor
        if executor is not None:
            executor.wake()  # its wait began before the timer was armed: wait again

    def _fire(self) -> None:
        with self._lock:
            left = self._quiet_left_s()
            if left > MIN_WAKE_PERIOD:   # a change came in meanwhile: wake again then
                self._arm(left)
                return
            try:
                self._timer.cancel()
            except InvalidHandle:  # the node is being destroyed
                return
        if not self._step():
            with self._lock:
                self._arm(BUSY_RETRY)
