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
The validator's topics: subscriptions, the bag's channels, the message callbacks (rclpy).

Every message is written to the bag as it comes (raw CDR, log time = receive time on the
node's clock), counted, decoded with :class:`transelevator_ros.core.cdr.Decoder` and handed
to the phases (:meth:`~transelevator_ros.nodes.validator_drive.PhasesMixin.on_stamped`,
``on_unstamped``).  Mixed into :class:`transelevator_ros.nodes.validator_node.ValidatorNode`.
"""

from collections import OrderedDict
import time

from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.srv import GetParameters
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from .qos import late_applied_qos, record_qos, schedule_qos
from ..core.metrics import NS_PER_S
from ..core.recording import Recording

VECTOR3 = 'geometry_msgs/msg/Vector3Stamped'
FLOAT64 = 'std_msgs/msg/Float64'


SEEN_APPLIED = 4096
"""Applied records remembered to take a message heard by both readers once."""


def once_each(callback):
    """Return ``callback`` for raw messages that drops a message already taken (bounded)."""
    seen: 'OrderedDict[bytes, None]' = OrderedDict()

    def on_message(raw):
        key = bytes(raw)
        if key in seen:
            return
        seen[key] = None
        if len(seen) > SEEN_APPLIED:
            seen.popitem(last=False)
        callback(raw)
    return on_message


class TopicsMixin:
    """Subscriptions, publisher and clients of the node; the callbacks feed the phases."""

    def _create_endpoints(self) -> None:
        from ..core.cdr import Decoder
        self.decode = Decoder()
        cfg, resolve = self.cfg, self.resolve_topic_name
        self.topics = {'applied': resolve(cfg['applied_voltages_topic']),
                       'pots': resolve(cfg['pot_voltages_topic']),
                       'joints': resolve(cfg['joint_states_topic']),
                       'commands': [resolve(t) for t in cfg['command_topics']],
                       'command_array': resolve(cfg['command_array_topic']),
                       'axis_pots': [resolve(t) for t in cfg['output_topics']],
                       'stamped': resolve(cfg['stamped_command_topic'])}
        self.rec = Recording({'u': self.reference.inputs, 'y': self.reference.outputs},
                             self.topics)
        self.sent_counter = self.rec.add_topic(self.topics['stamped'], 'U stamped commands')
        subscribe = self._subscribe
        self.output_subscriptions = {
            self.topics['pots']: subscribe(Vector3Stamped, 'pots', self._on_vector('pots')),
            self.topics['joints']: subscribe(JointState, 'joints', self._on_joints)}
        # two readers of the applied record, each message taken once: a transient-local one
        # gets the records a simulator latched before this node joined (an idle crane's
        # input), a volatile one matches any writer (a transient-local reader never matches
        # a volatile writer: a driver of the user's, a recording played back)
        applied = once_each(self._on_vector('applied'))
        subscribe(Vector3Stamped, 'applied', applied, late_applied_qos())
        subscribe(Vector3Stamped, 'applied', applied)
        for k, topic in enumerate(self.topics['commands']):
            subscribe(Float64, topic, self._on_float(self.rec.counters['commands'][k],
                                                     'command', k))
        subscribe(Float64MultiArray, 'command_array', self._on_command_array)
        for k, topic in enumerate(self.topics['axis_pots']):
            subscribe(Float64, topic, self._on_float(self.rec.counters['axis_pots'][k],
                                                     'axis_pot', k))
        if not cfg['drive']:
            subscribe(Vector3Stamped, 'stamped', self._on_sent)
            return
        self.stamped_publisher = self.create_publisher(Vector3Stamped, self.topics['stamped'],
                                                       schedule_qos())
        self.reset_client = self.create_client(Trigger, cfg['reset_service'])
        self._reset_name = self.resolve_service_name(cfg['reset_service'])
        self.pause_client = (self.create_client(SetBool, cfg['pause_service'])
                             if cfg['pause_service'] else None)
        if cfg['simulator_node']:
            self.parameters_client = self.create_client(
                GetParameters, f'{cfg["simulator_node"]}/get_parameters')

    def _subscribe(self, kind, key: str, callback, qos=None):
        topic = self.topics.get(key, key)
        return self.create_subscription(kind, topic, callback, qos or record_qos(), raw=True)

    def _open_bag(self) -> None:
        if not self.cfg['write_bag']:
            return
        from ..core.bagio import BagWriter
        self.bag = BagWriter(self.output_dir / 'bag')
        t = self.topics
        types = [(t['pots'], VECTOR3), (t['applied'], VECTOR3),
                 (t['joints'], 'sensor_msgs/msg/JointState')]
        types += [(topic, FLOAT64) for topic in t['axis_pots'] + t['commands']]
        types += [(t['command_array'], 'std_msgs/msg/Float64MultiArray'), (t['stamped'], VECTOR3)]
        for topic, msgtype in types:
            self.channels[topic] = self.bag.add_topic(topic, msgtype)
        self.run.bag = str(self.output_dir / 'bag')

    # --- messages --------------------------------------------------------------------------
    def _receive(self, topic: str, raw: bytes) -> int:
        """Write a message to the bag; return its receive time (ns, ROS clock)."""
        now = self.get_clock().now().nanoseconds
        self.last_message_wall = time.monotonic()
        self.messages_taken += 1
        if self.bag is not None:
            try:
                self.bag.write(self.channels[topic], now, raw)
            except Exception as exc:  # noqa: B902 (disk full, ...): keep scoring
                self.run.bag_error = f'bag write failed: {exc}'
                self.get_logger().error(self.run.bag_error)
                bag, self.bag = self.bag, None
                bag.abort()
        return now

    def _on_vector(self, kind: str):
        counter = self.rec.counters[kind]

        def on_message(raw):
            counter.received()
            now = self._receive(counter.topic, raw)
            stamp, values = self.decode.axis_vector(raw)
            self.on_stamped(kind, now, stamp, values)
        return on_message

    def _on_joints(self, raw) -> None:
        counter = self.rec.counters['joints']
        counter.received()
        now = self._receive(counter.topic, raw)
        stamp, position, velocity, effort = self.decode.joint_state(raw)
        self.on_stamped('joints', now, stamp, (position, velocity, effort))

    def _on_float(self, counter, kind: str, k: int):
        def on_message(raw):
            counter.received()
            now = self._receive(counter.topic, raw)
            self.on_unstamped(kind, k, now, (self.decode.float64(raw),))
        return on_message

    def _on_command_array(self, raw) -> None:
        counter = self.rec.counters['command_array']
        counter.received()
        now = self._receive(counter.topic, raw)
        values = self.decode.float64_array(raw)
        if len(values) == 3:
            self.on_unstamped('command', None, now, values)

    def _on_sent(self, raw) -> None:
        self.sent_counter.received()
        self._receive(self.sent_counter.topic, raw)

    def record_sent(self, message: Vector3Stamped) -> None:
        """Put a command this node published into the bag (drive mode)."""
        self.sent_counter.received()
        self.sent_counter.recorded()
        self._receive(self.sent_counter.topic, serialize_message(message))

    def _take(self, kind: str, received: int, stamp: int, payload) -> None:
        if kind == 'pots':
            reason = self.rec.take_outputs(received, stamp, payload)
        elif kind == 'joints':
            reason = self.rec.take_state(stamp, *payload)
        else:
            self.rec.take_applied(stamp, payload)
            reason = None
        if reason:
            self._restart(self.rec.counters[kind].topic, reason)

    def _restart(self, topic: str, reason: str) -> None:
        if self.phase in ('stopping', 'done'):
            return
        at = self.get_clock().now().nanoseconds
        self.run.restarts.append({'topic': topic, 'reason': reason, 'received_ns': at})
        self.get_logger().error(f'simulator restart detected on {topic}: {reason}; '
                                'stopping (the report covers the data before it)')
        self._finish_phase('restart')

    def _poll_graph(self) -> None:
        if self.finished or not self.recording:
            return
        topic = self.topics['pots']
        try:
            gids = {bytes(i.endpoint_gid) for i in self.get_publishers_info_by_topic(topic)}
        except Exception:  # noqa: B902 (graph query during shutdown)
            return
        if self.known_gids is None:
            self.known_gids = gids or None
        elif gids - self.known_gids:
            self._restart(topic, f'the {topic} publisher was replaced (new DDS GID): a new '
                          'simulator process')

    # --- the simulator ---------------------------------------------------------------------
    @staticmethod
    def parameters_request() -> GetParameters.Request:
        """Return the request for the simulator parameters the drive protocol uses."""
        return GetParameters.Request(names=['lockstep', 'publish_rate', 'command_timeout'])

    def take_simulator_parameters(self, response) -> None:
        """Take ``lockstep`` (protocol), ``publish_rate`` (window, end), ``command_timeout``."""
        values = list(response.values) if response is not None else []
        if len(values) == 3 and [v.type for v in values] == [1, 3, 3] and \
                values[1].double_value > 0:
            self.sim_lockstep = bool(values[0].bool_value)
            self.sim_period = int(round(NS_PER_S / values[1].double_value))
            self.sim_timeout = float(values[2].double_value)
        else:
            self.run.warnings.append('the simulator has no lockstep/publish_rate parameters: '
                                     'its mode and publish rate unknown')
        self.run.drive.update({'protocol': {True: 'lockstep', False: 'paced',
                                            None: 'unknown'}[self.sim_lockstep],
                               'simulator_publish_period_ns': self.sim_period,
                               'simulator_command_timeout_s': self.sim_timeout})

    def unmatched(self):
        """Return the topics where the simulator's endpoints do not match this node's yet."""
        names = [] if self.stamped_publisher.get_subscription_count() > 0 else [
            self.topics['stamped']]
        names += [topic for topic, subscription in self.output_subscriptions.items()
                  if subscription.get_publisher_count() == 0]
        return names
