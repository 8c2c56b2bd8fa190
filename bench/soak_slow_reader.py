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
Soak of sim_node in fast mode against a slow, lossless reader (run by hand; docs/benchmarks.md).

``python bench/soak_slow_reader.py [--seconds 180] [--delay 0.005] [--stop-at 0]``: sim_node
as fast as possible (publish 100 Hz, no per-axis topics), a reader in another process with
reliable KEEP_ALL subscriptions on the stamped outputs (``joint_states``, ``pot_voltages``)
that spends ``--delay`` s in each callback.  Reports every few seconds, and at the end, the
resident memory of both processes and the samples the reader got; checks that the stamps
each topic delivered are consecutive samples of the publish grid (none lost, none twice).
``--factor K`` runs it paced instead.  ``--stop-at T`` SIGSTOPs the reader after T s (and
resumes it at the end): what the simulator does for a reader that stops entirely.  Exit
status 1 when a sample was lost.
"""

import argparse
import json
import signal
import subprocess
import sys
import time

from bench_common import isolate, start_node, stop  # before numpy: OPENBLAS_NUM_THREADS

isolate()

import psutil  # noqa: E402

READER = r"""
import json, sys, time
import rclpy
from rclpy.executors import ExternalShutdownException
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import JointState
from transelevator_ros.nodes.qos import lossless_qos
delay = float(sys.argv[1])
rclpy.init()
node = rclpy.create_node('slow_reader')
state = {t: {'count': 0, 'first': None, 'last': None, 'bad': 0} for t in ('joints', 'pots')}
PERIOD_NS = 10_000_000
def callback(topic):
    record = state[topic]
    def on_message(message):
        ns = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        if record['last'] is not None and ns != record['last'] + PERIOD_NS:
            record['bad'] += 1
        if record['first'] is None:
            record['first'] = ns
        record['last'] = ns
        record['count'] += 1
        time.sleep(delay)
    return on_message
node.create_subscription(JointState, 'joint_states', callback('joints'), lossless_qos())
node.create_subscription(Vector3Stamped, 'pot_voltages', callback('pots'), lossless_qos())
def report():
    print(json.dumps(state), flush=True)
node.create_timer(2.0, report)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    report()
    rclpy.try_shutdown()
"""


def diagnostics_samples(line: str):
    """Return the reader's last report (dict) from one line of its output, or None."""
    try:
        return json.loads(line)
    except ValueError:
        return None


def main() -> int:
    """Run the soak; print the figures; status 1 if a sample was lost."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=180.0)
    parser.add_argument('--delay', type=float, default=0.005)
    parser.add_argument('--stop-at', type=float, default=0.0)
    parser.add_argument('--factor', type=float, default=0.0,
                        help='real_time_factor (0: fast mode, the soak)')
    args = parser.parse_args()
    reader = subprocess.Popen([sys.executable, '-c', READER, str(args.delay)],
                              stdout=subprocess.PIPE, text=True)
    time.sleep(3.0)  # the reader's subscriptions exist before the first sample
    sim = start_node('sim_node', ['-p', f'real_time_factor:={args.factor}',
                                  '-p', 'command_timeout:=0.0',
                                  '-p', 'publish_axis_topics:=false',
                                  '-p', 'publish_markers:=false'])
    sim_ps, reader_ps = psutil.Process(sim.pid), psutil.Process(reader.pid)
    time.sleep(5.0)
    first = {'sim': sim_ps.memory_info().rss / 1e6, 'reader': reader_ps.memory_info().rss / 1e6}
    start = time.monotonic()
    stopped = False
    peak = dict(first)
    while time.monotonic() - start < args.seconds:
        time.sleep(5.0)
        if args.stop_at and not stopped and time.monotonic() - start >= args.stop_at:
            reader.send_signal(signal.SIGSTOP)
            stopped = True
        now = {'sim': sim_ps.memory_info().rss / 1e6,
               'reader': reader_ps.memory_info().rss / 1e6}
        peak = {k: max(peak[k], now[k]) for k in now}
        print(f'{time.monotonic() - start:6.0f} s  RSS sim {now["sim"]:.1f} MB '
              f'reader {now["reader"]:.1f} MB' + ('  (reader stopped)' if stopped else ''),
              flush=True)
    if stopped:
        reader.send_signal(signal.SIGCONT)
    stop(sim)
    warnings = [line for line in sim.stderr.read().splitlines()
                if 'WARN' in line or 'acknowledged after' in line]
    print(f'sim_node warnings: {len(warnings)}' + ''.join(f'\n  {w}' for w in warnings[-5:]))
    time.sleep(2.0)
    stop(reader)
    report = None
    for line in reader.stdout.read().splitlines():
        report = diagnostics_samples(line) or report
    print(f'RSS sim {first["sim"]:.1f} -> peak {peak["sim"]:.1f} MB '
          f'(+{peak["sim"] - first["sim"]:.1f}), reader {first["reader"]:.1f} -> peak '
          f'{peak["reader"]:.1f} MB (+{peak["reader"] - first["reader"]:.1f})')
    lost = 0
    for topic, record in (report or {}).items():
        lost += record['bad']
        span = ((record['last'] - record['first']) / 1e9) if record['count'] else 0.0
        print(f'{topic}: {record["count"]} samples over {span:.2f} simulated s, '
              f'{record["bad"]} breaks in the stamp sequence')
    return 1 if lost or report is None else 0


if __name__ == '__main__':
    sys.exit(main())
