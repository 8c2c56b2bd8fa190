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
Peers that come and go, and cranes that must not hear each other.

- The command publisher (another process) dies mid-motion: the watchdog stops the axes.
- Two cranes in two namespaces and two cranes in two DDS domains run at once: no cross-talk.

Simulators run as subprocesses (``python -m transelevator_ros.nodes.sim_node``), the probes in this
process, each on a private rclpy Context.
"""

import os
import signal
import subprocess
import sys
import textwrap

from conftest import allocate_domain_id, release_domain_id
import pytest
import rclpy
from rclpy.context import Context
from ros_helpers import make_executor, node_process, SimProbe, spin_for, spin_until, \
    stop_process

TIMEOUT = 40.0

PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from std_msgs.msg import Float64
    from transelevator_ros.nodes.qos import command_qos
    rclpy.init()
    node = rclpy.create_node('doomed_controller')
    publisher = node.create_publisher(Float64, 'x/voltage_cmd', command_qos())
    print('publishing', flush=True)
    while True:
        publisher.publish(Float64(data=float(sys.argv[1])))
        time.sleep(0.02)
""")


def sim(*params, env=None):
    """Start a sim_node subprocess with ``name:=value`` parameters (``@from:=to`` remaps)."""
    args = []
    for item in params:
        args += ['-r', item[1:]] if item.startswith('@') else ['-p', item]
    return node_process('sim_node', *args, env=env)


@pytest.fixture
def context():
    """Yield a private rclpy Context on this module's domain."""
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def x_velocity(probe):
    """Latest x velocity seen on joint_states (m/s)."""
    return probe.joints[-1][1].velocity[0]


def test_a_dying_command_publisher_leaves_the_watchdog_to_stop_the_axis(context):
    process = sim('command_timeout:=0.3', 'publish_rate:=100.0')
    controller = subprocess.Popen([sys.executable, '-c', PUBLISHER, '10.0'],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env=dict(os.environ))
    executor = make_executor(context)
    probe = SimProbe(context)
    executor.add_node(probe.node)
    try:
        assert spin_until(executor, lambda: probe.joints and x_velocity(probe) > 0.01,
                          TIMEOUT), 'the controller never moved the travel axis'
        controller.send_signal(signal.SIGKILL)
        controller.wait(timeout=10)
        probe.clear()
        # within the timeout plus the electrical and mechanical transients (ms), x stops
        assert spin_until(executor, lambda: probe.joints and abs(x_velocity(probe)) < 1e-6,
                          TIMEOUT), 'the axis kept moving after its controller died'
        assert spin_until(executor, lambda: probe.latest_diagnostics('axis x')[0] is not None
                          and probe.latest_diagnostics('axis x')[0]['timed out'] == 'true',
                          TIMEOUT)
        values, _ = probe.latest_diagnostics('axis x')
        assert float(values['input voltage [V]']) == 0.0
        assert process.poll() is None, 'sim_node died with its peer'
        stopped_at = probe.joints[-1][1].position[0]
        spin_for(executor, 0.5)
        assert probe.joints[-1][1].position[0] == pytest.approx(stopped_at, abs=1e-9)
    finally:
        if controller.poll() is None:
            controller.kill()
        controller.communicate()
        executor.remove_node(probe.node)
        probe.destroy()
        executor.shutdown()
        code, _, err = stop_process(process)
    assert code == 0, err


def test_cranes_in_two_namespaces_and_two_domains_do_not_hear_each_other(context):
    other_domain = allocate_domain_id()
    other_env = {'ROS_DOMAIN_ID': str(other_domain)}
    processes = {
        'aisle1 here': sim('@__ns:=/aisle1', 'command_timeout:=0.0'),
        'aisle2 here': sim('@__ns:=/aisle2', 'command_timeout:=0.0'),
        'aisle1 there': sim('@__ns:=/aisle1', 'command_timeout:=0.0', env=other_env),
    }
    other = Context()
    rclpy.init(context=other, domain_id=other_domain)
    executor = make_executor(context)
    other_executor = make_executor(other)
    probes = {'aisle1 here': SimProbe(context, '/aisle1'),
              'aisle2 here': SimProbe(context, '/aisle2'),
              'aisle1 there': SimProbe(other, '/aisle1')}
    for name, probe in probes.items():
        (other_executor if name.endswith('there') else executor).add_node(probe.node)
    try:
        for name, probe in probes.items():
            ex = other_executor if name.endswith('there') else executor
            assert probe.wait_connected(ex, TIMEOUT), f'{name} did not connect'
        # one subscriber per command topic in each domain: no crane is matched twice
        assert all(p.get_subscription_count() == 1
                   for probe in probes.values() for p in probe.commands)
        # drive the fork of aisle1 in this domain only
        probes['aisle1 here'].send(2, 4.0)
        assert spin_until(executor, lambda: probes['aisle1 here'].joints[-1][1].position[2]
                          > 0.05, TIMEOUT)
        spin_for(other_executor, 1.0)
        for name in ('aisle2 here', 'aisle1 there'):
            probe = probes[name]
            ex = other_executor if name.endswith('there') else executor
            probe.clear()
            assert spin_until(ex, lambda probe=probe: len(probe.joints) >= 5, TIMEOUT)
            assert all(m.position[2] == 0.0 and m.velocity[2] == 0.0
                       for _, m in probe.joints), f'{name} moved: cross-talk'
            assert all(v == 0.0 for _, v in probe.pot[2])
    finally:
        for probe in probes.values():
            probe.destroy()
        executor.shutdown()
        other_executor.shutdown()
        rclpy.try_shutdown(context=other)
        codes = {name: stop_process(p) for name, p in processes.items()}
        release_domain_id(other_domain)
    for name, (code, _, err) in codes.items():
        assert code == 0, f'{name}: {err}'
