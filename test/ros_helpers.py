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
Helpers of the node tests that the public testing API does not cover.

Cranes are started and driven through :mod:`transelevator_ros.testing` (the fixtures of its
pytest plugin); here: a private rclpy Context and spinning for tests with nodes of their own,
any node module as a subprocess (the validator), bag writing for test data, and the offline
reference of a recorded run.
"""

import contextlib
import os
import signal
import subprocess
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


@contextlib.contextmanager
def ros_context():
    """Yield a private, initialised rclpy Context (shut down on exit)."""
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def spin_until(executor, predicate, timeout: float, step: float = 0.01) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` s pass; return it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return bool(predicate())


def matched_by(node, names):
    """
    Return a predicate: every sim node of ``names`` has matched ``node``'s readers so far.

    A sim publishes a sample once (lockstep: in answer to a command); if its writer has not
    yet matched a reader then, that reader never gets it.  ``get_publisher_count()`` says only
    that the reader matched the writer, not the other way round.  Discovery data reaches the
    sim in the order the readers were made, so a status of it on the /diagnostics reader made
    here (last) says it has matched the earlier ones too (as ``SimClient.wait_matched``).

    :param names: fully qualified node names, e.g. ``'/transelevator_sim'``
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    seen = set()
    node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda message: seen.update(s.name.split(': ')[0] for s in message.status),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    return lambda: all(name in seen for name in names)


def make_executor(context) -> SingleThreadedExecutor:
    """Return a SingleThreadedExecutor on ``context``."""
    return SingleThreadedExecutor(context=context)


def node_process(module: str, *ros_args: str, args=(), env=None, **popen) -> subprocess.Popen:
    """
    Start ``python -m transelevator_ros.nodes.<module>`` with ``--ros-args`` ``ros_args``.

    The child inherits this process's DDS isolation (ROS_DOMAIN_ID, localhost discovery).
    """
    command = [sys.executable, '-m', f'transelevator_ros.nodes.{module}', *args]
    if ros_args:
        command += ['--ros-args', *ros_args]
    child_env = dict(os.environ)
    child_env.setdefault('PYTHONUNBUFFERED', '1')
    if env:
        child_env.update(env)
    popen.setdefault('stdout', subprocess.PIPE)
    popen.setdefault('stderr', subprocess.PIPE)
    popen.setdefault('text', True)
    return subprocess.Popen(command, env=child_env, **popen)


def stop_process(process: subprocess.Popen, sig=signal.SIGINT, timeout: float = 15.0):
    """Send ``sig`` and wait; kill on timeout. Return (returncode, stdout, stderr)."""
    if process.poll() is None:
        process.send_signal(sig)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return process.returncode, out, err


def write_float64_bag(path, series, storage='mcap'):
    """
    Write a rosbag2 bag of std_msgs/msg/Float64 topics with ``rosbags`` (test data).

    ``series`` maps a topic name to a list of (log time in ns, value).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    typestore = get_typestore(Stores.ROS2_JAZZY)
    float64 = typestore.types['std_msgs/msg/Float64']
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for topic, samples in series.items():
            connection = writer.add_connection(topic, float64.__msgtype__, typestore=typestore)
            for stamp, value in samples:
                writer.write(connection, int(stamp),
                             typestore.serialize_cdr(float64(data=float(value)),
                                                     float64.__msgtype__))


def offline_reference(applied, end: float, initial_position=(0.0, 0.0, 0.0), start: float = 0.0,
                      physics_rate: float = 1000.0):
    """
    Run the offline simulator on a crane's applied record from ``start`` to ``end`` (s).

    ``applied`` are :class:`~transelevator_ros.testing.VectorSample` records (U1 U2 U3 from
    their stamp on), the honest record of the inputs; the run starts at rest at
    ``initial_position`` at ``start``.  Returns a function: simulated time -> state (9,).
    """
    import numpy as np

    from transelevator_ros.core.model import TranselevatorModel
    from transelevator_ros.tools.simulate import InputSchedule, run

    stamps = [r.stamp for r in applied]
    assert stamps == sorted(stamps), 'applied_voltages records arrived out of order'
    dt = 1.0 / physics_rate
    first = round(start * physics_rate)
    records = [(round(r.t * physics_rate) - first, r.values) for r in applied
               if round(r.t * physics_rate) >= first]
    if not records or records[0][0] > 0:
        records.insert(0, (0, (0.0, 0.0, 0.0)))
    times = np.array([step * dt for step, _ in records])
    values = np.array([u for _, u in records], dtype=float)
    steps = round(end * physics_rate) - first
    result = run(TranselevatorModel(), InputSchedule(times, values), steps * dt, dt,
                 initial_position)

    def state_at(t: float):
        return result.states[round(t * physics_rate) - first]
    return state_at


def suspend_for(sim, seconds: float) -> None:
    """
    Stop the sim process for ``seconds`` of wall time (SIGSTOP), the client spinning meanwhile.

    A stimulus, not a synchronisation: the paced sim falls behind the wall clock by at least
    that much, whatever the load.
    """
    sim.process.suspend()
    try:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            sim.executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0.0)))
    finally:
        sim.process.resume()
