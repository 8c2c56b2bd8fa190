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
The validator's phases: passive recording, and the drive at intended simulated times.

A state machine ticked every 20 ms of wall time; what depends on the crane's progress runs
in the sample callbacks, on the stamps.  Drive mode (docs/validator.md, "Drive protocol"):
read the simulator's ``lockstep`` and ``publish_rate`` parameters, wait until its endpoints
match, pause it (paced), reset it twice, take ``t0`` from the stamps
(:class:`~transelevator_ros.core.drive_protocol.ResetMarker`), send the first window of the
stamped schedule, resume it, and from then on keep the schedule a window ahead of the
latest sample received (:class:`~transelevator_ros.core.drive_protocol.WindowedSender`);
0 V at ``t0 + duration``.  Mixed into
:class:`transelevator_ros.nodes.validator_node.ValidatorNode`.
"""

from collections import deque
import time
from typing import Optional

from rclpy.duration import Duration
from std_srvs.srv import SetBool, Trigger

from .sim_outputs import time_msg, vector_msg
from ..core.drive_protocol import (commands_in, grid_end, hold_for, ResetMarker,
                                   window_for, WindowedSender)
from ..core.metrics import NS_PER_S

SETTLE_S = 0.3
"""Wall time without a message of the window before the recording is closed."""
ASK_AGAIN_S = 1.0
"""s of wall time without a reply after which get_parameters is asked again."""
PRE_T0 = 10_000
"""Stamped messages kept while the reset step is located (replayed from t0 on)."""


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
        self.get_logger().info(f'recording ended: {why}')
        if self.latest_stamp is not None and self.rec.t0 is not None and (
                self.run.t_end is None or self.latest_stamp < self.run.t_end):
            self.run.t_end = max(self.latest_stamp, self.rec.t0)  # interrupted: up to here
        if self.sender is not None and not self.sender.done:
            self._send(self.sender.stop(self.latest_stamp or self.sender.t0))
        if self.paused_by_us:
            self._resume()
        self.taking_unstamped = False
        self._enter('stopping')
        self.last_window_message = time.monotonic()

    def _tick(self) -> None:
        if self.finished:
            return
        if self.phase == 'stopping':
            now = time.monotonic()
            if now - self.last_window_message >= SETTLE_S or self._timed_out():
                self.recording = False
                self.phase = 'done'
                self.finished = True
            return
        if self.stop_requested:
            self._finish_phase('stop requested (signal)')
        elif self.cfg['drive']:
            self._drive_tick()
        else:
            self._passive_tick()

    def _silent(self) -> bool:
        if time.monotonic() - self.last_message_wall > self.cfg['startup_timeout']:
            self._fail(f'no messages for {self.cfg["startup_timeout"]} s while recording '
                       '(simulator gone?)')
            return True
        return False

    # --- samples ---------------------------------------------------------------------------
    def on_stamped(self, kind: str, received: int, stamp: int, payload) -> None:
        """Route a stamped sample ('pots', 'joints', 'applied') by phase and stamp."""
        if kind != 'applied':
            self.latest_stamp = stamp if self.latest_stamp is None else max(
                self.latest_stamp, stamp)
        if self.cfg['drive']:
            if self.rec.t0 is None:
                if self.marker is not None:
                    if kind == 'pots':
                        self.marker.add(stamp)
                    self.pre_t0.append((kind, received, stamp, payload))
                return
            if stamp < self.rec.t0 or not self.recording:
                return
        elif not self.recording:
            return
        elif self.rec.t0 is None and kind != 'applied':
            self._start_passive_stamps(stamp)
        if self.run.t_end is not None and stamp > self.run.t_end:
            if kind == 'pots' and self.phase == 'driving':
                self._drive_sample(stamp)
            return
        if self.phase == 'stopping':
            self.last_window_message = time.monotonic()
        self._take(kind, received, stamp, payload)
        if kind == 'pots' and self.phase == 'driving':
            self._drive_sample(stamp)

    def on_unstamped(self, kind: str, k: Optional[int], received: int, values) -> None:
        """Route a command or per-axis potentiometer sample (receive-time stamps)."""
        if not self.taking_unstamped:
            return
        if self.rec.origins['receive'] is None:
            self.rec.start('receive', received, self._duration_ns())
            self.run.t_end_receive = (received + self._duration_ns()
                                      if self._duration_ns() else None)
            self._announce()
        if self.run.t_end_receive is not None and received > self.run.t_end_receive:
            return
        if kind == 'command':
            self.rec.take_command(k, received, values)
        else:
            self.rec.take_axis_output(k, received, values[0])

    def _duration_ns(self) -> int:
        return int(round(self.cfg['duration'] * NS_PER_S))

    # --- passive ---------------------------------------------------------------------------
    def _announce(self) -> None:
        if not self.cfg['drive'] and self.phase in ('setup', 'waiting'):
            if not getattr(self, '_announced', False):
                self._announced = True
                self.get_logger().info('first message received: recording')

    def _start_passive_stamps(self, stamp: int) -> None:
        self._announce()
        self.rec.start('stamp', stamp, self._duration_ns())
        self.run.t0, self.run.t0_source = stamp, 'stamp of the first sample received'
        self.run.t_end = stamp + self._duration_ns() if self._duration_ns() else None

    def _passive_tick(self) -> None:
        if self.phase == 'setup':
            self.recording = self.taking_unstamped = True
            self._enter('waiting')
        if self.phase == 'waiting':
            if self.rec.t0 is not None or self.rec.origins['receive'] is not None:
                self._enter('recording')
                self.last_message_wall = time.monotonic()
            elif self._timed_out():
                self._fail(f'no messages on any recorded topic within startup_timeout '
                           f'{self.cfg["startup_timeout"]} s')
            return
        if self.run.t_end is not None and self.latest_stamp is not None and \
                self.latest_stamp >= self.run.t_end:
            self._finish_phase(f'duration {self.cfg["duration"]} s of simulated time reached')
        elif self.rec.t0 is None and self.run.t_end_receive is not None and \
                self.get_clock().now().nanoseconds >= self.run.t_end_receive:
            self._finish_phase(f'duration {self.cfg["duration"]} s reached (validator clock)')
        else:
            self._silent()

    # --- drive: setup ----------------------------------------------------------------------
    def _drive_tick(self) -> None:
        if self.phase == 'setup':
            self._enter('services')
        handler = getattr(self, f'_phase_{self.phase}', None)
        if handler is not None:
            handler()

    def _phase_services(self) -> None:
        if not self.reset_client.service_is_ready():
            if self._timed_out():
                self._fail(f'simulator not found: no service {self._reset_name} within '
                           f'startup_timeout {self.cfg["startup_timeout"]} s')
            return
        if self.parameters_client is not None and self.parameters_client.service_is_ready():
            self._ask_parameters()
            self._enter('parameters')
        elif self.parameters_client is None or self._timed_out():
            if self.parameters_client is not None:
                self.run.warnings.append(f'the simulator node {self.cfg["simulator_node"]!r} '
                                         'did not answer: its mode and publish rate unknown')
            self._enter('matching')

    def _ask_parameters(self) -> None:
        self._future = self.parameters_client.call_async(self.parameters_request())
        self._asked = time.monotonic()

    def _phase_parameters(self) -> None:
        if self._future.done():
            self.take_simulator_parameters(self._future.result())
            self._enter('matching')
        elif self._timed_out():
            self.run.warnings.append('the simulator did not answer get_parameters')
            self._enter('matching')
        elif time.monotonic() - self._asked > ASK_AGAIN_S:
            # a reply is lost when the simulator's reply writer had not yet matched this
            # node's reader (a service is "ready" once this side has matched); asking is
            # harmless, so ask again.  An answer also says the simulator has matched the
            # readers made before that one (discovery keeps their order): outputs, services.
            self.parameters_client.remove_pending_request(self._future)
            self._ask_parameters()

    def _phase_matching(self) -> None:
        unmatched = self.unmatched()
        if not unmatched:
            self._pause_or_reset()
        elif self._timed_out():
            self._fail(f'no simulator endpoints matched on {", ".join(unmatched)} within '
                       f'startup_timeout {self.cfg["startup_timeout"]} s')

    def _pause_or_reset(self) -> None:
        """
        Paced: pause.  Lockstep: make sure it is not paused (an earlier run may have).

        A simulator known to run paced (its ``lockstep`` parameter false) without a pause
        service is refused here: the two resets could not show that, since on a loaded
        machine both may land between two of its steps (the same stamp, as if stopped).
        With the mode unknown, the reset marker is all there is to go by.
        """
        if self.pause_client is not None and self.pause_client.service_is_ready():
            self._future = self.pause_client.call_async(
                SetBool.Request(data=self.sim_lockstep is not True))
            self._enter('pausing')
        elif self.sim_lockstep is not False:
            self._reset()
        elif self.pause_client is None or self._timed_out():
            why = ('no pause_service is set' if self.pause_client is None else
                   f'its pause service {self.cfg["pause_service"]!r} did not come up within '
                   f'startup_timeout {self.cfg["startup_timeout"]} s')
            self._fail(f'the simulator runs paced (lockstep false) and {why}: its commands '
                       'could not take effect at their simulated times (it needs lockstep '
                       'or a pause service)')

    def _phase_pausing(self) -> None:
        if self._future.done():
            self.paused_by_us = self.sim_lockstep is not True
            self._reset()
        elif self._timed_out():
            self._fail('the simulator did not answer the pause request')

    def _reset(self) -> None:
        self.marker = ResetMarker()
        self.pre_t0 = deque(maxlen=PRE_T0)
        self.resets = 0
        self._future = self.reset_client.call_async(Trigger.Request())
        self._enter('resetting')

    def _phase_resetting(self) -> None:
        if self._future.done():
            result = self._future.result()
            if result is None or not result.success:
                message = result.message if result is not None else 'no response'
                self._fail(f'the simulator refused the reset: {message}')
                return
            self.resets += 1
            if self.resets == 1:  # the second reset marks the reset step in the stamps
                self._future = self.reset_client.call_async(Trigger.Request())
                self.phase_started = time.monotonic()
            else:
                self._enter('locating')
        elif self._timed_out():
            self._fail('the simulator did not answer the reset request')

    def _phase_locating(self) -> None:
        if self.marker.t0 is not None:
            self._start_drive(self.marker.t0)
        elif self._timed_out():
            self._fail('no two samples with the same stamp after two resets: the simulator '
                       'kept running between them (it needs lockstep or a pause service)')

    # --- drive: the schedule -----------------------------------------------------------------
    def _start_drive(self, t0: int) -> None:
        duration = self._duration_ns()
        self.run.t0, self.run.t0_source = t0, 'stamp of the reset sample (two resets, one step)'
        self.run.t_end = t0 + duration
        self.rec.start('stamp', t0, duration)
        now = self.get_clock().now().nanoseconds
        self.rec.start('receive', now, duration)
        self.run.t_end_receive = now + duration
        self.recording = self.taking_unstamped = True
        self.last_message_wall = time.monotonic()
        window, why = window_for(self.cfg['schedule_window'], self.sim_period,
                                 self.sim_lockstep is not False, self.cfg['schedule_lead'])
        self.sender = WindowedSender(self.schedule, t0, t0 + duration, window,
                                     hold_for(self.sim_timeout))
        self.run.drive.update({'t0_ns': t0, 'end_ns': t0 + duration, 'window_s':
                               window / NS_PER_S, 'window': why})
        replay, self.pre_t0 = self.pre_t0, deque()
        for kind, received, stamp, payload in replay:
            self.on_stamped(kind, received, stamp, payload)
        self._send(self.sender.advance(t0))
        self.get_logger().info(f'driving from the reset at simulated time {t0 / NS_PER_S:.6f} s '
                               f'({why})')
        self._enter('acking' if self.paused_by_us else 'driving')

    def _phase_acking(self) -> None:
        # paced: resume once the first window reached the simulator's reader
        if self.stamped_publisher.wait_for_all_acked(Duration(seconds=0)) or self._timed_out():
            self._resume()
            self._enter('driving')
            if self.latest_stamp is not None:
                self._drive_sample(self.latest_stamp)

    def _resume(self) -> None:
        if self.pause_client is not None and self.paused_by_us:
            self.paused_by_us = False
            try:
                self.pause_client.call_async(SetBool.Request(data=False))
            except Exception:  # noqa: B902 (context already shut down)
                pass

    def _phase_driving(self) -> None:
        self._silent()

    def _drive_sample(self, stamp: int) -> None:
        self._send(self.sender.advance(stamp))
        period = self.sim_period or self.rec.counters['pots'].period
        if self.sender.done and grid_end(self.run.t_end, period, stamp):
            self._finish_phase(f'duration {self.cfg["duration"]} s of simulated time reached')

    def _send(self, commands) -> None:
        for stamp, values in commands:
            message = vector_msg(time_msg(stamp), values)
            try:
                self.stamped_publisher.publish(message)
            except Exception:  # noqa: B902 (context already shut down)
                return
            self.record_sent(message)
        if commands:
            self.run.drive['commands_sent'] = self.run.drive.get('commands_sent', 0) + \
                len(commands)
            self.get_logger().debug(f'sent {commands_in(commands)}')
