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

"""Messages of controller_node: goals from JointTrajectory, estimates, /diagnostics statuses."""

from typing import List

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..core.controller import CraneController, Point
from ..core.model import FREE, HELD_LOWER, HELD_UPPER
from ..core.observer import Estimate

GOAL_STATUS = 'goal'

LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
          'error': DiagnosticStatus.ERROR}
"""Suffix of the controller's goal status name: ``<node>: goal``."""


def points_of(message: JointTrajectory) -> List[Point]:
    """Return the points of a JointTrajectory (time_from_start in s)."""
    return [Point(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9,
                  [float(v) for v in p.positions], [float(v) for v in p.velocities])
            for p in message.points]


def estimate_of(message: JointState, controller: CraneController) -> Estimate:
    """
    Return an observer_node's estimate as :class:`Estimate`, in axis order.

    An axis exactly on a stop at rest counts as held there (the observer puts a held axis
    on its stop with v = 0).  :raises ValueError: names missing
    """
    names = list(message.name)
    missing = [n for n in controller.joint_names if n not in names]
    if missing or len(message.position) < len(names) or len(message.velocity) < len(names):
        raise ValueError(f'it lacks {missing or "positions or velocities"}')
    order = [names.index(n) for n in controller.joint_names]
    position = np.array([message.position[j] for j in order])
    velocity = np.array([message.velocity[j] for j in order])
    effort = np.array([message.effort[j] if len(message.effort) > j else 0.0 for j in order])
    km = np.array([ax.torque_constant for ax in controller.model.params.axes])
    top = controller.model.upper_bounds
    modes = tuple(HELD_LOWER if q <= 0.0 and v == 0.0 else HELD_UPPER if q >= top[k]
                  and v == 0.0 else FREE for k, (q, v) in enumerate(zip(position, velocity)))
    stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
    return Estimate(stamp, position, velocity, effort / km, effort, np.zeros(3), modes)


def _mm(values) -> str:
    return ' '.join(f'{v * 1e3:.4f}' for v in values)


def goal_status(node) -> List[DiagnosticStatus]:
    """Return the statuses ``<node>: goal`` (progress, errors) and ``<node>: design``."""
    controller: CraneController = node.controller
    name = node.get_fully_qualified_name()
    status = controller.status()
    goal = DiagnosticStatus(name=f'{name}: {GOAL_STATUS}', hardware_id=name)
    goal.level = LEVELS[status.level]
    goal.message = status.message or status.state
    if node.last_rejection and node.rejected and 'refused' not in goal.message:
        goal.level = max(goal.level, DiagnosticStatus.WARN)
        goal.message = f'{goal.message}; last goal refused: {node.last_rejection}'
    abort = status.abort
    delays = controller.delays
    estimate = controller.estimate
    values = {
        'goal': str(status.goal),
        'state': status.state,
        'progress': f'{status.progress:.3f}',
        'goal start [s]': f'{controller.goal_start:.6f}',
        'planned end [s]': f'{controller.goal_end:.6f}',
        'arrival [s]': '' if status.arrival is None else f'{status.arrival:.6f}',
        'targets [m]': ' '.join('-' if t is None else f'{t:.6f}' for t in status.targets),
        'tracking error [mm]': _mm(status.tracking_error),
        'target error (estimated) [mm]': _mm(status.target_error),
        'axis modes': ', '.join(status.modes),
        'estimated position [m]': '' if estimate is None else ' '.join(
            f'{q:.6f}' for q in estimate.position),
        'estimated velocity [m/s]': '' if estimate is None else ' '.join(
            f'{v:.6f}' for v in estimate.velocity),
        'estimated payload [kg]': f'{controller.payload_estimate():.3f}',
        'told payload [kg]': f'{controller.model.params.payload_mass:.3f}',
        'simulated time [s]': f'{controller.time:.6f}',
        'commands sent': str(node.commands),
        'goals refused': str(node.rejected),
        'last refusal': node.last_rejection,
        'aborts': str(controller.aborts),
        'abort reason': '' if abort is None else abort.reason,
        'abort axis': '' if abort is None else abort.axis,
        'abort error': '' if abort is None else f'{abort.error:.6g}',
        'abort limit': '' if abort is None else f'{abort.limit:.6g}',
        'abort time [s]': '' if abort is None else f'{abort.time:.6f}',
        'command delay last / mean / worst [ms]': (
            '' if delays.last is None else
            f'{delays.last * 1e3:.2f} {delays.mean() * 1e3:.2f} {delays.worst * 1e3:.2f}'),
        'delay limit [ms]': f'{controller.delay_limit() * 1e3:.2f}',
        'delay margins x z y [ms]': ' '.join(f'{s.delay_margin * 1e3:.2f}'
                                             for s in controller.servos),
        'longest sample gap [ms]': f'{controller.longest_gap * 1e3:.2f}',
    }
    if node.pipeline is not None:
        values.update(node.pipeline.status_values())
    goal.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    design = DiagnosticStatus(name=f'{name}: design', hardware_id=name,
                              level=DiagnosticStatus.OK,
                              message=f'LQR at {1.0 / controller.settings.period:g} Hz')
    design.values = [KeyValue(key=k, value=v) for k, v in controller.describe_design().items()]
    return [goal, design]
