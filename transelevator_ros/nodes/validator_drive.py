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
The validator's phases (wall-clock state machine): passive recording and drive mode.

Drive mode: find the simulator's services, pause it, reset it, wait until its endpoints match
this node's, let in-flight messages settle, publish the first command while it is paused,
resume it and publish the reference's input profile at ``command_rate`` until ``duration``
(ROS clock) has passed; then command 0 V and let that reach the simulator and the bag.
Passive mode: wait for a first message, record until ``duration`` or a signal.
Mixed into :class:`transelevator_ros.nodes.validator_node.ValidatorNode`.
"""

import re
import time
from typing import Tuple

from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from ..core.metrics import NS_PER_S

RESET_TIME = re.compile(r'at simulated time ([0-9]+(?:\.[0-9]*)?) s')
"""sim_node's reset response: the simulated time of the reset."""
SETTLE_S = 0.3
"""Wall time given to in-flight messages and commands while the simulator is paused."""


class PhasesMixin:
    """The phases of a run; the node provides cfg, clients, publishers and the recording."""

    # --- common ----------------------------------------------------------------------------
    def _enter(self, phase: str) -> None:
        self.phase = phase
        self.phase_started = time.monotonic()

    def _timed_out(self) -> bool:
        return time.monotonic() - self.phase_started > self.cfg['startup_timeout']

    def _fail(self, message: str) -> None:
        self.run.missing.append(message)
        self.get_logger().error(message)
        self._finish_phase('failed')

    def _finish_phase(self, why: str) -> None:
        if self.phase in ('done', 'stopping'):
            return
        self.recording = False
        self.get_logger().info(f'recording ended: {why}')
        if self.cfg['drive'] and self.command_publishers:
            try:
                for publisher in self.command_publishers:
                    publisher.publish(Float64(data=0.0))
            except Exception:  # noqa: B902 (context already shut down)
                pass
            self._enter('stopping')  # spin a little longer: the stop reaches sim and bag
            return
        self.phase = 'done'
        self.finished = True

    def _tick(self) -> None:
        if self.finished:
            return
        if self.phase == 'stopping':
            if time.monotonic() - self.phase_started >= SETTLE_S:
                self.phase = 'done'
                self.finished = True
            return
        if self.stop_requested:
            self._finish_phase('stop requested (signal)')
        elif self.cfg['drive']:
            self._drive_tick()
        else:
            self._passive_tick()

    def _start_recording(self, t0: int, source: str) -> None:
        self.run.t0, self.run.t0_source = t0, source
        self.rec.start(t0, int(self.cfg['duration'] * NS_PER_S))

    def _check_recording(self) -> None:
        duration = self.cfg['duration']
        now = self.get_clock().now().nanoseconds
        if duration > 0 and now - self.run.t0 >= int(duration * NS_PER_S):
            self.run.t_end = self.run.t0 + int(duration * NS_PER_S)
            self._finish_phase(f'duration {duration} s reached')
        elif time.monotonic() - self.last_message_wall > self.cfg['startup_timeout']:
            self.run.missing.append(f'no messages for {self.cfg["startup_timeout"]} s while '
                                    'recording (simulator gone?)')
            self._finish_phase('silence')

    # --- passive ---------------------------------------------------------------------------
    def _passive_tick(self) -> None:
        if self.phase == 'setup':
            self.recording = True
            self._enter('waiting')
        if self.phase == 'waiting':
            if self.run.t0 is not None:
                self._enter('recording')
                self.last_message_wall = time.monotonic()
            elif self._timed_out():
                self._fail(f'no messages on any recorded topic within startup_timeout '
                           f'{self.cfg["startup_timeout"]} s')
            return
        self._check_recording()

    # --- drive -----------------------------------------------------------------------------
    def _drive_tick(self) -> None:
        if self.phase == 'setup':
            self._enter('services')
        handler = getattr(self, f'_phase_{self.phase}', None)
        if handler is not None:
            handler()

    def _phase_services(self) -> None:
        if self.reset_client.service_is_ready():
            self.use_pause = bool(self.pause_client and self.pause_client.service_is_ready())
            if self.use_pause:
                self._future = self.pause_client.call_async(SetBool.Request(data=True))
                self._enter('pausing')
            else:
                self._call_reset()
        elif self._timed_out():
            self._fail(f'simulator not found: no service {self._reset_name} within '
                       f'startup_timeout {self.cfg["startup_timeout"]} s')

    def _phase_pausing(self) -> None:
        if self._future.done():
            self._call_reset()
        elif self._timed_out():
            self._fail('the simulator did not answer the pause request')

    def _call_reset(self) -> None:
        self._future = self.reset_client.call_async(Trigger.Request())
        self._enter('resetting')

    def _phase_resetting(self) -> None:
        if self._future.done():
            result = self._future.result()
            if result is None or not result.success:
                message = result.message if result is not None else 'no response'
                self._fail(f'the simulator refused the reset: {message}')
                return
            self.reset_message = result.message
            self._enter('matching')
        elif self._timed_out():
            self._fail('the simulator did not answer the reset request')

    def _unmatched(self):
        own = 1  # this node's own recording subscription on each command topic
        names = [p.topic_name for p in self.command_publishers
                 if p.get_subscription_count() <= own]
        names += [topic for topic, subscription in self.output_subscriptions.items()
                  if subscription.get_publisher_count() == 0]
        return names

    def _phase_matching(self) -> None:
        unmatched = self._unmatched()
        if not unmatched:
            self._enter('settling')
        elif self._timed_out():
            self._fail(f'no simulator endpoints matched on {", ".join(unmatched)} within '
                       f'startup_timeout {self.cfg["startup_timeout"]} s')

    def _phase_settling(self) -> None:
        if time.monotonic() - self.phase_started < SETTLE_S:
            return
        self.rec.clear()
        self.recording = True
        self._publish_profile(0)
        if self.use_pause:
            self._enter('commanding')
        else:
            self._start_drive()

    def _phase_commanding(self) -> None:
        # the first command reaches the paused simulator before time runs again
        if time.monotonic() - self.phase_started >= SETTLE_S:
            self._start_recording(*self._paused_start())
            self._future = self.pause_client.call_async(SetBool.Request(data=False))
            self._start_drive()

    def _phase_driving(self) -> None:
        self._check_recording()

    def _paused_start(self) -> Tuple[int, str]:
        """
        Return the time from which the first command acts: the paused simulator time.

        sim_node's reset response says ``at simulated time S s``; with ``use_sim_time`` that
        is the validator's time base (the ``/clock`` it publishes may lag it by up to one
        publish period, the last sample before the pause).  Otherwise the validator's clock.
        """
        now = self.get_clock().now().nanoseconds
        match = RESET_TIME.search(getattr(self, 'reset_message', '') or '')
        if match and self.get_parameter('use_sim_time').value:
            reported = round(float(match.group(1)) * NS_PER_S)
            if abs(reported - now) < NS_PER_S:  # a sanity bound on the parsed value
                return reported, 'simulated time in the reset response'
        return now, 'validator clock at the end of the pause'

    def _start_drive(self) -> None:
        if self.run.t0 is None:
            self._start_recording(self.get_clock().now().nanoseconds,
                                  'validator clock at the first command')
        self._enter('driving')
        self.last_message_wall = time.monotonic()
        self._command_timer = self.create_timer(1.0 / self.cfg['command_rate'],
                                                self._command_tick)
        self.get_logger().info('driving: publishing the reference input profile')

    def _command_tick(self) -> None:
        if self.phase == 'driving' and self.run.t0 is not None:
            self._publish_profile(self.get_clock().now().nanoseconds - self.run.t0)

    def _publish_profile(self, t_ns: int) -> None:
        for publisher, value in zip(self.command_publishers, self.reference.input_at(t_ns)):
            publisher.publish(Float64(data=float(value)))
