# Copyright 2026 The transelevator_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
One crane of a fleet_node: a sim_node without timers of its own, stepped by its fleet.

:class:`FleetCrane` is :class:`~transelevator_ros.nodes.sim_node.TranselevatorSimulator`
(the same node, topics, services, parameters and diagnostics) with the few hooks where a
lone node uses its own timers overridden: the fleet's stepping thread advances it, publishes
its /diagnostics and the one ``/clock``; its entry points (subscriptions, services, parameter
callbacks, run on the executor's thread) hold the crane's lock, which the stepping thread
takes too.  Two behaviours differ from a lone sim_node, because the fleet has one time:

- the settings of that time (:data:`FLEET_WIDE`) are the same on every crane and cannot be
  changed at run time (refused with the reason);
- ``pause: false`` resumes the crane at the fleet's time, from the state it was paused in
  (the steps in between are skipped, not simulated; the publish grid restarts there, as at
  a reset).  A lockstep fleet has no common time: there a crane resumes where it paused;
- ``publish_markers`` defaults to false (:data:`OFF_IN_A_FLEET`): a MarkerArray costs 0.4 ms
  to build, so 100 cranes at 10 Hz would spend 40 % of a core on pictures nobody looks at.
  Given at start (``-p``, a params file) or set at run time, it works as in sim_node.
"""

import threading
import time
from typing import List

from rclpy.parameter import Parameter

from .sim_node import TranselevatorSimulator

FLEET_WIDE = ('physics_rate', 'real_time_factor', 'lockstep', 'publish_clock', 'max_lag')
"""Settings of the fleet's one time: the same on every crane, fixed at start."""

FLEET_PARAMETERS = ('cranes', 'namespace_prefix')
"""The fleet node's own parameters (``-p`` hands them to every node of the process)."""

OFF_IN_A_FLEET = {'publish_markers': False}
"""Defaults that differ in a fleet, unless given at start."""


class FleetCrane(TranselevatorSimulator):
    """
    A crane stepped by a :class:`~transelevator_ros.nodes.fleet_node.Fleet`.

    :param fleet: the fleet (its ``pacer``, ``step``, ``wake()``, ``schedule_changed()``)
    :param kwargs: as for a Node (``context``, ``namespace``, ``parameter_overrides``)
    """

    OWNS_CLOCK = False
    FOREIGN_PARAMETERS = FLEET_PARAMETERS

    def __init__(self, fleet, **kwargs):
        self._fleet = fleet
        self.lock = threading.RLock()
        self._diagnostics_period = 1.0
        self.diagnostics_due = 0.0
        super().__init__(**kwargs)

    def fleet_value(self, name: str):
        """Return the value of a fleet-wide setting on this crane."""
        return self.get_parameter(name).value

    # --- the hooks of TranselevatorSimulator -----------------------------------------------
    def _start(self) -> None:
        for name, value in OFF_IN_A_FLEET.items():
            if not self.has_parameter(name):  # not given at start: declared as a given value
                self.declare_parameter(name, value)
        super()._start()

    def _locked(self, callback):
        lock = self.lock

        def locked(*args):
            with lock:
                return callback(*args)
        return locked

    def _start_diagnostics(self, rate: float) -> None:
        self._diagnostics_period = 1.0 / rate
        self.diagnostics_due = time.monotonic() + self._diagnostics_period

    def _restart_schedule(self) -> None:
        self._fleet.schedule_changed()

    def _wake(self) -> None:
        self._fleet.wake()

    def _rest(self) -> None:
        pass

    def _resume(self) -> None:
        if not self._lockstep:
            self.rejoin(self._fleet.step)

    def _refused(self, parameters: List[Parameter]) -> str:
        names = [p.name for p in parameters if p.name in FLEET_WIDE
                 and p.value != self.get_parameter(p.name).value]
        if not names:
            return ''
        return (f'{", ".join(names)}: the same for every crane of a fleet_node (one time), '
                'set at start (-p or a /** params file)')

    # --- driven by the fleet's stepping thread (which holds the lock) ------------------------
    def running(self) -> bool:
        """Whether the crane advances with the fleet (not paused)."""
        return not self._paused

    def paced_to(self, target: int) -> None:
        """Paced fleet: publish what is due up to ``target``."""
        self._paced_to(target)

    def slip_to(self, reached: int, dropped: int) -> None:
        """Paced fleet fell behind: run to ``reached``, drop the rest of the backlog."""
        self._slip_to(reached, dropped)

    def publish_until(self, target: int) -> None:
        """Fast fleet: publish every sample up to ``target``."""
        self._publish_until(target)

    def lockstep_run(self) -> bool:
        """Lockstep: run towards the horizon for one tick budget; return whether still behind."""
        if self._paused or self.core.step >= self._horizon:
            return False
        self._lockstep_tick()
        return not self._paused and self.core.step < self._horizon

    def rejoin(self, step: int) -> None:
        """Continue at ``step`` (the fleet's time) from the current state, steps skipped."""
        if step <= self.core.step:
            return
        self.core.skip_to(step)
        self.outputs.publish_applied(self.core.drain_applied())
        self.grid.restart(self.core.step)
        self._publish_until(self.core.step)

    def sample_period_steps(self) -> float:
        """Physics steps per output sample."""
        return self.grid.ratio

    def diagnostics_if_due(self, now: float) -> None:
        """Publish /diagnostics if its period has passed (wall clock)."""
        if now < self.diagnostics_due:
            return
        self.diagnostics_due = max(self.diagnostics_due + self._diagnostics_period,
                                   now + 0.5 * self._diagnostics_period)
        self._publish_diagnostics()
