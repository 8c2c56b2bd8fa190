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

- The command publisher (another process) dies mid-motion: the watchdog stops the axis.
- Two cranes in two namespaces and two cranes in two DDS domains run at once: no cross-talk.
"""

import signal
import subprocess
import sys
import textwrap

import pytest

from transelevator_ros.testing import between

PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from std_msgs.msg import Float64
    from transelevator_ros.nodes.qos import command_qos
    rclpy.init()
    node = rclpy.create_node('doomed_controller')
    publisher = node.create_publisher(Float64, 'x/voltage_cmd', command_qos())
    print('publishing', flush=True)
    while True:  # a controller's own rhythm, 50 Hz of its wall clock
        publisher.publish(Float64(data=float(sys.argv[1])))
        time.sleep(0.02)
""")


@pytest.mark.transelevator_sim({'command_timeout': 0.3})
def test_a_dying_command_publisher_leaves_the_watchdog_to_stop_the_axis(transelevator_sim):
    sim = transelevator_sim
    controller = subprocess.Popen([sys.executable, '-c', PUBLISHER, '10.0'],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env=sim.environment)
    try:
        sim.wait_for(lambda: sim.latest_state.velocity[0] > 0.005, sim_timeout=30.0,
                     message='the controller moves the travel axis')
        controller.send_signal(signal.SIGKILL)
        controller.wait(timeout=30)
        sim.wait_for(lambda: sim.latest_applied[0] == 0.0, sim_timeout=5.0,
                     message='the watchdog cuts x')
        assert any(r.values[0] == 10.0 for r in sim.applied), 'it had applied 10 V'
        sim.wait_for(lambda: abs(sim.latest_state.velocity[0]) < 1e-6, sim_timeout=5.0,
                     message='x stops')
        stopped = sim.latest_state
        values, _ = sim.next_diagnostic_status('axis x')
        assert values['timed out'] == 'true' and float(values['input voltage [V]']) == 0.0
        sim.wait_until(stopped.t + 0.5)
        after = between(sim.states, since=stopped.t)
        assert all(abs(s.position[0] - stopped.position[0]) < 1e-5
                   and abs(s.velocity[0]) < 1e-6 for s in after), 'and stays (braked by its EMF)'
        assert sim.latest_applied[0] == 0.0, 'no command since: the axis stays at 0 V'
        assert sim.process.poll() is None, 'sim_node outlived its peer'
    finally:
        if controller.poll() is None:
            controller.kill()
        controller.communicate()


LOCKSTEP = {'lockstep': True, 'command_timeout': 0.0}


def test_cranes_in_two_namespaces_and_two_domains_do_not_hear_each_other(
        transelevator_sim_factory):
    factory = transelevator_sim_factory
    here = factory(LOCKSTEP, namespace='/aisle1')
    beside = factory(LOCKSTEP, namespace='/aisle2', domain_id=here.domain_id)
    there = factory(LOCKSTEP, namespace='/aisle1')
    assert there.domain_id != here.domain_id
    assert here.fully_qualified_name == '/aisle1/transelevator_sim'
    for crane in (here, beside, there):
        crane.spin_until(lambda crane=crane: crane.node.count_subscribers('voltage_cmd') > 0)
        assert crane.node.count_subscribers('voltage_cmd') == 1, 'one crane per topic'
    here.advance(1.0, (0.0, 0.0, 4.0))
    assert here.latest_position[2] > 0.05
    for crane in (beside, there):
        crane.advance(1.0)
        assert all(s.position == (0.0, 0.0, 0.0) for s in crane.states), 'no cross-talk'
        assert all(p.values[2] == 0.0 for p in crane.pots)
    here.spin_until(lambda: '/aisle2/transelevator_sim: axis y' in status_names(here),
                    message='the diagnostics of the crane beside')
    assert '/aisle1/transelevator_sim: axis y' in status_names(here)
    there.next_diagnostic_status('axis y', count=3)
    assert not any(name.startswith('/aisle2/') for name in status_names(there)), \
        'the other domain sees nothing of this one'


def status_names(crane):
    """Names of every /diagnostics status the crane's client received."""
    return {status.name for message in crane.diagnostics for status in message.status}
