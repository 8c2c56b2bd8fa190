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
What the observer and the controller know of the crane: its parameters, told and followed.

Both nodes declare the crane's parameters under the simulator's own names (every physical
parameter, ``payload_mass`` included, and ``physics_rate``, ``publish_rate``,
``voltage_limit``, ``sensor_noise_std``, ``adc_bits``, ``joint_names``), so one ``/**``
params file configures the simulator and them alike; another node's names in such a file
are ignored, a name no node of the package knows is refused at start
(:mod:`~transelevator_ros.nodes.parameter_check`).  With ``follow_sim`` (the default)
they are also told by the simulator itself: its values are read once it answers
(``get_parameters``) and every change it announces on
``/parameter_events`` (a payload set by storage_cycle, say) is copied onto the node's own
parameter of the same name, so ``ros2 param get`` shows what the node is told.
"""

from typing import Callable, Dict, List, Sequence

from rcl_interfaces.msg import ParameterEvent, ParameterType, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from .sim_parameters import coerce, Declaration, integers_as_doubles, parameter_table, \
    StartupError
from ..core.model import TranselevatorModel
from ..core.params import flat_parameter_names, ParameterError, TranselevatorParams
from ..core.settings import RCL_PARAMETERS, SIM_NODE_NAME

SETTINGS = ('physics_rate', 'publish_rate', 'voltage_limit', 'sensor_noise_std', 'adc_bits',
            'joint_names')
"""sim_node settings the estimator and the controller must share with the simulator."""

CRANE_NAMES = tuple(flat_parameter_names()) + SETTINGS
"""Every parameter followed from the simulator."""


def crane_table() -> List[Declaration]:
    """Return declarations of :data:`CRANE_NAMES` (the simulator's descriptors, changeable)."""
    table = []
    for entry in parameter_table():
        if entry.name in CRANE_NAMES:
            entry.descriptor.read_only = False
            table.append(entry)
    return table


def declare(node: Node, table: Sequence[Declaration]) -> None:
    """
    Declare ``table`` on a node created with automatic declaration of overrides.

    Values given at start are kept (an integer accepted for a double); other names given
    (another node's part of a shared ``/**`` file) are undeclared again.

    :raises StartupError: a value of the wrong type
    """
    given = {name: node.get_parameter(name).value
             for name in node.list_parameters([], 0).names}
    known = {entry.name for entry in table}
    for name in given:
        if name not in known and name not in RCL_PARAMETERS:
            node.undeclare_parameter(name)
    for entry in table:
        value = entry.default
        if entry.name in given:
            value = coerce(entry.name, entry.default, given[entry.name])
            node.undeclare_parameter(entry.name)
        node.declare_parameter(entry.name, value, entry.descriptor, ignore_override=True)
    node.add_pre_set_parameters_callback(integers_as_doubles(node))


def crane_values(node: Node) -> Dict[str, object]:
    """Return the current values of :data:`CRANE_NAMES` on ``node``."""
    return {name: node.get_parameter(name).value for name in CRANE_NAMES}


def crane_model(values: Dict[str, object]) -> TranselevatorModel:
    """
    Return the model the values describe.

    :raises ParameterError: an impossible value (names it)
    """
    params = TranselevatorParams.from_flat(
        {name: values[name] for name in flat_parameter_names()})
    if values['publish_rate'] > values['physics_rate']:
        raise ParameterError('publish_rate exceeds physics_rate')
    ratio = values['physics_rate'] / values['publish_rate']
    if abs(ratio - round(ratio)) > 1e-6:
        raise ParameterError(f'physics_rate / publish_rate = {ratio:g} must be a whole number '
                             'for the estimator')
    if len(values['voltage_limit']) != 3 or len(values['joint_names']) != 3:
        raise ParameterError('voltage_limit and joint_names need 3 values (x z y)')
    return TranselevatorModel(params)


def value_of(message_value):
    """Python value of an rcl_interfaces/ParameterValue (arrays as lists)."""
    value = parameter_value_to_python(message_value)
    return list(value) if hasattr(value, '__len__') and not isinstance(value, str) else value


def _same(a, b) -> bool:
    if hasattr(a, '__len__') and not isinstance(a, str):
        return hasattr(b, '__len__') and list(a) == list(b)
    return a == b


class SimFollower:
    """
    Copies the simulator's :data:`CRANE_NAMES` onto ``node``'s own parameters.

    :param node: the node (its parameters are declared)
    :param sim_name: the simulator node's name, resolved in ``node``'s namespace
    :param log: where to say what was followed
    """

    def __init__(self, node: Node, sim_name: str = SIM_NODE_NAME,
                 log: Callable[[str], None] = None):
        self.node = node
        namespace = node.get_namespace().rstrip('/')
        self.sim_name = sim_name if sim_name.startswith('/') else f'{namespace}/{sim_name}'
        self.log = log or node.get_logger().info
        self.synced = False
        self.client = AsyncParameterClient(node, self.sim_name)
        self._future = None
        self._events = node.create_subscription(ParameterEvent, '/parameter_events',
                                                self._on_event, 100)
        self._timer = node.create_timer(0.2, self._poll)

    def _poll(self) -> None:
        if self.synced:
            self._timer.cancel()
            return
        if self._future is None and self.client.services_are_ready():
            self._future = self.client.get_parameters(list(CRANE_NAMES))
            self._future.add_done_callback(self._on_values)

    def _on_values(self, future) -> None:
        self._future = None
        result = future.result()
        if result is None or len(result.values) != len(CRANE_NAMES):
            return
        values = {name: value_of(v) for name, v in zip(CRANE_NAMES, result.values)
                  if v.type != ParameterType.PARAMETER_NOT_SET}
        self._apply(values)
        self.synced = True
        self.log(f'following the crane parameters of {self.sim_name}')

    def _on_event(self, event: ParameterEvent) -> None:
        if event.node != self.sim_name:
            return
        values = {p.name: value_of(p.value) for p in list(event.new_parameters)
                  + list(event.changed_parameters) if p.name in CRANE_NAMES}
        if values:
            self._apply(values)

    def _apply(self, values: Dict[str, object]) -> None:
        current = crane_values(self.node)
        changed = [Parameter(name, value=value) for name, value in values.items()
                   if not _same(value, current.get(name))]
        if not changed:
            return
        results = self.node.set_parameters_atomically(changed)
        if not results.successful:
            self.node.get_logger().warning(
                f'cannot follow {self.sim_name}: {results.reason}')


def reject_or_accept(check: Callable[[], None]) -> SetParametersResult:
    """Run ``check``; a ParameterError or StartupError becomes a rejected parameter set."""
    try:
        check()
    except (ParameterError, StartupError) as exc:
        return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)
