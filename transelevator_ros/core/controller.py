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
The reference position controller of the crane: goals in, voltages out (no rclpy).

:class:`CraneController` takes goals in the shape of a ``trajectory_msgs/JointTrajectory``
(joint names and points), checks them against the travel, and drives one
:class:`~transelevator_ros.core.servo.AxisServo` per axis from the observer's estimate.

Goals:

- one point: go there, each axis in minimum time under ``reference_fraction`` of its
  voltage limit (the point's ``time_from_start`` is not used);
- several points: follow them in time (cubic Hermite through positions and, if given,
  velocities, ending at rest), refused if the timing needs more voltage than allowed;
- a position must lie in ``[margin, qmax - margin]``, or be exactly ``0`` or ``qmax``: rest
  on that stop (home is all three axes on their lower stops).  Only a single point may
  name a stop, and an axis resting on a stop leaves it with a single point.

A refused goal changes nothing (the crane does not move) and its reason is returned.

A goal is judged as ros2_control's joint_trajectory_controller judges one: an estimated
error from the reference beyond ``path_tolerance`` while it runs, or an axis outside
``goal_tolerance`` ``goal_time`` after its planned end, aborts it; so does a loop that is
late (a command delay beyond ``delay_share`` of the delay margin on ``late_samples``
commands in a row, :mod:`~transelevator_ros.core.supervision`) or stalled (a gap between
answered samples as long).  An aborted crane is stopped without feedback (0 V on the travel
and the fork, the told load's hold voltage on the lift: no delay can destabilise it) until
the next goal, which is planned from where the crane is.  Arrival is not latched: an axis
that leaves its goal tolerance afterwards is reported (state ``left the goal``).
"""

import math
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .model import TranselevatorModel
from .observer import Estimate
from .params import AXES
from .servo import AxisServo, feasible, ServoSettings
from .supervision import Abort, DelayWatch
from .timed_reference import hermite_reference, MAX_TIMED_DURATION, MAX_TIMED_POINTS
from .trajectory import TrajectoryError

JOINT_NAMES = ('x_travel', 'z_lift', 'y_fork')
"""Default joint names, in axis order x z y (the simulator's ``joint_names``)."""

STOP_TOLERANCE = 1e-9
"""m: a target this close to 0 or qmax names that stop."""


class GoalError(ValueError):
    """A goal the controller refuses (the message says why; nothing moves)."""


class Point(NamedTuple):
    """One trajectory point: seconds from the start, positions (m), velocities (m/s) or ()."""

    time: float
    positions: Sequence[float]
    velocities: Sequence[float] = ()


class Status(NamedTuple):
    """What the controller reports: goal number, state, progress and errors."""

    goal: int
    state: str
    progress: float
    targets: Tuple[Optional[float], ...]
    tracking_error: Tuple[float, float, float]
    target_error: Tuple[float, float, float]
    modes: Tuple[str, str, str]
    arrival: Optional[float]
    message: str
    level: str = 'ok'
    """'ok', 'warn' (a refusal or an axis off its goal after the arrival), 'error' (aborted)."""
    abort: Optional[Abort] = None


class CraneController:
    """
    Three :class:`AxisServo`, a goal checker and the progress of the current goal.

    :param model: the model with the parameters as told (payload included)
    :param settings: :class:`ServoSettings`
    :param joint_names: names of the x, z, y joints
    """

    def __init__(self, model: TranselevatorModel, settings: ServoSettings = ServoSettings(),
                 joint_names: Sequence[str] = JOINT_NAMES):
        self.settings = settings
        self.joint_names = tuple(joint_names)
        self.servos = [AxisServo(k, model, settings) for k in range(3)]
        self.model = model
        self.started = False
        self.goal = 0
        self.goal_start = 0.0
        self.goal_end = 0.0
        self.arrival: Optional[float] = None
        self._settled_since: Optional[float] = None
        self.state = 'waiting for the first estimate'
        self.message = ''
        self.time = 0.0
        self._estimate: Optional[Estimate] = None
        self.abort: Optional[Abort] = None
        self.aborts = 0
        self.off_goal = ''
        self.delays = DelayWatch()
        self._late_streak = 0
        self._last_sample: Optional[float] = None
        self._planned: Optional[Tuple[float, bool]] = None  # (plan time, crane quiet before)
        self.longest_gap = 0.0

    @property
    def estimate(self) -> Optional[Estimate]:
        """Return the latest estimate the controller acted on (None before the first)."""
        return self._estimate

    def set_model(self, model: TranselevatorModel) -> None:
        """Take new parameters (payload told): redesign every axis, replan moves."""
        self.model = model
        for servo in self.servos:
            servo.set_model(model)

    # --- goals --------------------------------------------------------------------------------
    def _axes_of(self, names: Sequence[str]) -> List[int]:
        axes = []
        for name in names:
            if name not in self.joint_names:
                raise GoalError(f'unknown joint {name!r}; known: {", ".join(self.joint_names)}')
            axis = self.joint_names.index(name)
            if axis in axes:
                raise GoalError(f'joint {name!r} is named twice')
            axes.append(axis)
        if not axes:
            raise GoalError('the trajectory names no joint')
        return axes

    def check_position(self, axis: int, q: float, allow_stop: bool = True) -> int:
        """
        Check a target of ``axis``; return -1/+1 for a stop, 0 for a position.

        :raises GoalError: not finite, or outside ``[margin, qmax - margin]`` and not a stop
        """
        name = self.joint_names[axis]
        top = float(self.model.upper_bounds[axis])
        margin = self.settings.margin
        if not math.isfinite(q):
            raise GoalError(f'{name}: target {q!r} is not a finite position')
        if allow_stop and abs(q) <= STOP_TOLERANCE:
            return -1
        if allow_stop and abs(q - top) <= STOP_TOLERANCE:
            return 1
        if not margin <= q <= top - margin:
            where = ' (or exactly 0 or the travel, to rest on a stop)' if allow_stop else ''
            raise GoalError(f'{name}: target {q:.6g} m is outside the allowed range '
                            f'[{margin:.6g}, {top - margin:.6g}] m{where}: the travel is '
                            f'[0, {top:.6g}] m with a {margin * 1e3:.3g} mm margin')
        return 0

    def submit(self, t: float, names: Sequence[str], points: Sequence[Point]) -> float:
        """
        Accept a goal at time ``t`` (s); return its planned end time.

        :raises GoalError: the goal is refused (nothing changes)
        """
        if len(points) > MAX_TIMED_POINTS:
            raise GoalError(f'the trajectory has {len(points)} points: at most '
                            f'{MAX_TIMED_POINTS} are taken')
        axes = self._axes_of(names)
        if not points:
            raise GoalError('the trajectory has no point')
        for number, point in enumerate(points):
            if len(point.positions) != len(axes):
                raise GoalError(f'point {number} has {len(point.positions)} positions for '
                                f'{len(axes)} joints')
            if point.velocities and len(point.velocities) != len(axes):
                raise GoalError(f'point {number} has {len(point.velocities)} velocities for '
                                f'{len(axes)} joints')
            if not all(math.isfinite(float(v)) for v in point.velocities):
                raise GoalError(f'point {number} has a velocity that is not finite')
            if not math.isfinite(float(point.time)):
                raise GoalError(f'point {number} has time {point.time!r}')
            if len(points) > 1 and float(point.time) > MAX_TIMED_DURATION:
                raise GoalError(f'point {number} is at {float(point.time):.6g} s: at most '
                                f'{MAX_TIMED_DURATION:g} s are taken')
        if not self.started:
            raise GoalError('no estimate of the crane yet (is the simulator publishing?)')
        # a crane seated, stopped or holding at its goal may wait for the plan: its command
        # holds it meanwhile, and the path check judges where it is when the plan starts
        quiet = self.state in ('idle', 'arrived') or all(
            servo.seat or servo.open_loop for servo in self.servos)
        if any(servo.open_loop for servo in self.servos):
            self._restart(t)
        for axis in axes:
            reason = self.servos[axis].can_move()
            if reason:
                raise GoalError(f'{self.joint_names[axis]}: {reason}')
        if len(points) == 1:
            stops = [self.check_position(a, float(q)) for a, q in zip(axes, points[0].positions)]
            end = t
            for axis, q, stop in zip(axes, points[0].positions, stops):
                end = max(end, self.servos[axis].go_to(t, float(q), stop))
        else:
            end = self._submit_timed(t, axes, points)
        self.goal += 1
        self.goal_start, self.goal_end = t, end
        self.arrival, self._settled_since = None, None
        self.abort, self.off_goal, self._late_streak = None, '', 0
        self._planned = (t, quiet)
        self.state = 'moving'
        self.message = f'goal {self.goal} accepted'
        return end

    def _restart(self, t: float) -> None:
        """Take the stopped axes over again from the latest estimate (after an abort)."""
        estimate = self._estimate
        for k, servo in enumerate(self.servos):
            if servo.open_loop:
                servo.start(t, float(estimate.position[k]), estimate.modes[k])

    def _submit_timed(self, t: float, axes: List[int], points: Sequence[Point]) -> float:
        times = [0.0] + [float(p.time) for p in points]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise GoalError('point times must be positive and strictly increasing')
        references = []
        for j, axis in enumerate(axes):
            servo = self.servos[axis]
            if servo.seat:
                raise GoalError(f'{self.joint_names[axis]} rests on a stop: leave it with a '
                                'single point first')
            for p in points:
                self.check_position(axis, float(p.positions[j]), allow_stop=False)
            start_state = servo.reference_state(t)
            positions = [start_state[0]] + [float(p.positions[j]) for p in points]
            velocities = [start_state[1]] + [
                float(p.velocities[j]) if p.velocities else 0.0 for p in points]
            velocities[-1] = 0.0
            try:
                reference = hermite_reference(self.model, axis, t, self.settings.period, times,
                                              positions, velocities)
            except TrajectoryError as exc:
                raise GoalError(str(exc)) from None
            reason = feasible(reference, servo.u_max)
            if reason:
                raise GoalError(f'{self.joint_names[axis]}: the timing {reason}')
            references.append((servo, reference))
        for servo, reference in references:
            servo.follow(reference)
        return t + times[-1]

    # --- control ------------------------------------------------------------------------------
    def step(self, estimate: Estimate) -> np.ndarray:
        """Voltages (3,) for the sample of ``estimate`` (its stamp is the sample time)."""
        t = estimate.stamp * 1e-9
        self.time = t
        self._estimate = estimate
        if not self.started:
            for k, servo in enumerate(self.servos):
                servo.start(t, float(estimate.position[k]), estimate.modes[k])
            self.started = True
            self.state = 'idle'
        quiet = all(s.seat or s.open_loop for s in self.servos)
        if self._planned is not None:
            quiet = self._planned[1]
            self._shift_plan(t - self._planned[0] - self.settings.period)
            self._planned = None
        if self._last_sample is not None:
            gap = t - self._last_sample
            self.longest_gap = max(self.longest_gap, gap)
            limit = self.delay_limit() + self.settings.period
            if gap > limit * (1.0 + 1e-9) and not quiet:
                self._abort(t, f'stalled: no sample answered for {gap * 1e3:.1f} ms, the '
                            f'loop tolerates {limit * 1e3:.1f} ms', self._tightest(),
                            gap, limit)
        self._last_sample = t
        u = np.empty(3)
        for k, servo in enumerate(self.servos):
            state = (estimate.position[k], estimate.velocity[k], estimate.current[k])
            u[k] = servo.step(t, state, float(estimate.disturbance[k]), estimate.modes[k])
        self._update_progress(t, estimate)
        if not any(servo.open_loop for servo in self.servos):
            self._check_path(t)
        self.delays.sent(estimate.stamp, u)
        return u

    def _shift_plan(self, late: float) -> None:
        """
        Start a new goal's plan ``late`` s later (the first sample after it came late).

        Planning takes time (about a second of CPU for three minimum-time moves on a loaded
        machine): a plan made at the latest sample would otherwise be entered that far
        into its course.  The crane was seated, stopped or holding at its last goal
        meanwhile (a goal accepted while it was moving counts the gap as a stall below).
        """
        if late <= 0.5 * self.settings.period:
            return
        for servo in self.servos:
            for reference in servo.plan:
                reference.start += late
        self.goal_start += late
        self.goal_end += late

    # --- supervision --------------------------------------------------------------------------
    def _tightest(self) -> int:
        feedback = [s for s in self.servos if not s.seat and not s.open_loop] or self.servos
        return min(feedback, key=lambda s: s.delay_margin).axis

    def delay_limit(self) -> float:
        """Return the longest command delay (s) the feedback loops running now tolerate."""
        margins = [s.delay_margin for s in self.servos if not s.seat and not s.open_loop]
        return self.settings.delay_share * min(margins) if margins else math.inf

    def applied(self, stamp_ns: int, voltages) -> Optional[float]:
        """
        Take an applied-input record (the simulator's ``applied_voltages``).

        Return the delay (s) of the command it shows (None if it matches none sent); a
        delay beyond :meth:`delay_limit` on ``late_samples`` commands in a row aborts.
        """
        delay = self.delays.applied(stamp_ns, voltages)
        if delay is None:
            return None
        limit = self.delay_limit()
        self._late_streak = self._late_streak + 1 if delay > limit else 0
        if self._late_streak >= self.settings.late_samples:
            self._late_streak = 0
            self._abort(self.time, f'late: commands took {delay * 1e3:.1f} ms to act '
                        f'({self.settings.late_samples} in a row), the loop tolerates '
                        f'{limit * 1e3:.1f} ms', self._tightest(), delay, limit)
        return delay

    def _abort(self, t: float, reason: str, axis: int = -1, error: float = 0.0,
               limit: float = 0.0) -> None:
        """Stop every axis without feedback and say why (a goal running is aborted)."""
        if all(s.open_loop or s.seat for s in self.servos):
            return  # already stopped: nothing runs that could be aborted
        name = self.joint_names[axis] if axis >= 0 else ''
        for servo in self.servos:
            servo.stop_open_loop()
        self.abort = Abort(t, reason, name, float(error), float(limit))
        self.aborts += 1
        self.state = 'aborted'
        what = f'goal {self.goal} aborted' if self.goal else 'holding aborted'
        self.message = f'{what} at {t:.3f} s: {reason}; the crane is stopped'
        self.arrival = None

    def _check_path(self, t: float) -> None:
        if self.goal == 0 or self.state == 'aborted':
            return
        if self.arrival is None:
            for k, servo in enumerate(self.servos):
                limit = self.settings.path_tolerance[k]
                error = float(servo.error[0])
                if limit > 0.0 and abs(error) > limit:
                    self._abort(t, f'{self.joint_names[k]}: path error {error * 1e3:.2f} mm, '
                                f'path_tolerance {limit * 1e3:.2f} mm', k, error, limit)
                    return
            if t > self.goal_end + self.settings.goal_time:
                self._judge_at_goal_time(t)
            return
        off = self._off_goal()
        if off and not self.off_goal:
            self.state = 'left the goal'
        elif not off and self.off_goal:
            self.state = 'arrived'
        self.off_goal = off

    def _goal_errors(self) -> List[Tuple[int, float, float]]:
        """(axis, error m, tolerance m) of the axes outside their goal tolerance."""
        out = []
        for k, servo in enumerate(self.servos):
            if servo.seat or servo.target is None:
                continue
            # the settle test's low-passed error once the plan is over (sensor noise on a
            # still axis is not a departure), the estimate's before
            error = (float(servo.smoothed[0]) if servo.last_time >= servo.planned_end()
                     else float(self._estimate.position[k]) - servo.target)
            limit = self.settings.goal_tolerance[k]
            if abs(error) > limit:
                out.append((k, error, limit))
        return out

    def _off_goal(self) -> str:
        errors = self._goal_errors()
        return '; '.join(f'{self.joint_names[k]} {e * 1e3:.2f} mm off its target '
                         f'(goal_tolerance {limit * 1e3:.2f} mm)' for k, e, limit in errors)

    def _judge_at_goal_time(self, t: float) -> None:
        errors = self._goal_errors()
        if not errors:
            self.arrival = t
            self.state = 'arrived'
            self.message = (f'goal {self.goal} reached within goal_tolerance in '
                            f'{t - self.goal_start:.4f} s')
            return
        k, error, limit = max(errors, key=lambda e: abs(e[1]) / e[2])
        self._abort(t, f'{self.joint_names[k]}: {error * 1e3:.2f} mm off its target '
                    f'{self.settings.goal_time:g} s after the planned end, goal_tolerance '
                    f'{limit * 1e3:.2f} mm', k, error, limit)

    def _update_progress(self, t: float, estimate: Estimate) -> None:
        if self.goal == 0 or self.arrival is not None or self.state == 'aborted':
            return
        settled = all(servo.settled() for servo in self.servos)
        if not settled:
            self._settled_since = None
            return
        if self._settled_since is None:
            self._settled_since = t
        if t - self._settled_since >= self.settings.settle_time:
            self.arrival = self._settled_since
            self.state = 'arrived'
            self.message = (f'goal {self.goal} reached in '
                            f'{self.arrival - self.goal_start:.4f} s')

    def status(self) -> Status:
        """Return the goal's progress, the errors (m) and the mode of each axis."""
        estimate = self._estimate
        span = max(self.goal_end - self.goal_start, 1e-9)
        progress = 1.0 if self.arrival is not None else min(
            max((self.time - self.goal_start) / span, 0.0), 1.0) if self.goal else 0.0
        tracking = tuple(float(s.error[0]) for s in self.servos)
        target_error = tuple(
            float(estimate.position[k] - s.target) if estimate is not None and s.target
            is not None else 0.0 for k, s in enumerate(self.servos))
        level = 'error' if self.state == 'aborted' else 'warn' if self.off_goal else 'ok'
        message = self.message + (f'; left the goal: {self.off_goal}' if self.off_goal else '')
        return Status(self.goal, self.state, progress,
                      tuple(s.target for s in self.servos), tracking, target_error,
                      tuple(s.mode_name() for s in self.servos), self.arrival, message,
                      level, self.abort)

    def payload_estimate(self) -> float:
        """
        Return the payload (kg) the lift's disturbance estimate implies.

        A load heavier than told pulls the lift down, which the observer sees as a negative
        input disturbance ``d`` (V) on z; ``d km / R`` is that force (eq. 23 with i = U/R), so
        the estimate is ``told - d km / (R g)``.
        """
        params = self.model.params
        if self._estimate is None or params.gravity <= 0.0:
            return params.payload_mass
        z = params.axes[1]
        force = float(self._estimate.disturbance[1]) * z.torque_constant / z.resistance
        return params.payload_mass - force / params.gravity

    def describe_design(self) -> Dict[str, str]:
        """Gains and closed-loop poles per axis, for diagnostics and docs."""
        out = {}
        for axis, servo in zip(AXES, self.servos):
            out[f'{axis} gain [V/m, V s/m, V/A, V/(m s)]'] = ' '.join(
                f'{g:.4g}' for g in servo.gain)
            out[f'{axis} closed-loop poles [1/s]'] = ' '.join(
                f'{p.real:.4g}{p.imag:+.3g}j' if abs(p.imag) > 1e-9 else f'{p.real:.4g}'
                for p in sorted(servo.poles, key=lambda p: p.real))
        return out
