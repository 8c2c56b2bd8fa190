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
Benchmark: validator_node recording a sim_node at its highest publish rate.

Usage: ``python bench/bench_validator.py [--duration 60] [--publish-rate 1000]
[--executors single events]``.  For each executor the simulator (real time, physics and
publishing at ``--publish-rate``, ``publish_clock`` on so its ``joint_states`` stamps lie on
an exact grid) runs while a passive validator records for ``--duration`` s, then reports:

- messages lost: ``joint_states`` from gaps in the stamp grid (exact); each potentiometer
  topic: ticks spanned by ``joint_states`` minus its messages in the bag, less one for the
  ends (0 when none is missing); with the ``single`` executor also the DDS
  publication-sequence gaps the validator counted (exact);
- the simulator's achieved publish rate (ticks in the bag per wall second): on a loaded
  machine the simulator, not the validator, may be what limits the rate;
- CPU use of the validator process while recording (psutil, % of one core);
- bag size per minute of recording;
- messages per second recorded.

Domain isolation: ``ROS_DOMAIN_ID`` (default 42 here) and localhost discovery.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

import psutil

ROOT = Path(__file__).resolve().parent.parent


def start(module, *params):
    command = [sys.executable, '-m', f'transelevator_ros.nodes.{module}', '--ros-args']
    for param in params:
        command += ['-p', param]
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault('ROS_DOMAIN_ID', '42')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


class Lines:
    """Background reader of a child's output."""

    def __init__(self, process):
        self.lines = []
        self.thread = threading.Thread(target=self._read, args=(process.stdout,), daemon=True)
        self.thread.start()

    def _read(self, stream):
        for line in iter(stream.readline, ''):
            self.lines.append((time.monotonic(), line))

    def wait_for(self, text, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for stamp, line in list(self.lines):
                if text in line:
                    return stamp
            time.sleep(0.02)
        raise RuntimeError(f'{text!r} not seen; output:\n' + ''.join(
            line for _, line in self.lines))


def bag_losses(bag, publish_rate):
    """Losses from the bag: joint_states stamp-grid gaps and per-topic shortfalls."""
    import numpy as np
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores

    typestore = get_typestore(Stores.ROS2_JAZZY)
    period = round(1e9 / publish_rate)
    stamps, counts = [], {}
    with Reader(bag) as reader:
        for connection in reader.connections:
            counts[connection.topic] = connection.msgcount
        js = [c for c in reader.connections if c.topic == '/joint_states']
        for connection, _, raw in reader.messages(connections=js):
            header = typestore.deserialize_cdr(raw, connection.msgtype).header
            stamps.append(header.stamp.sec * 1_000_000_000 + header.stamp.nanosec)
    stamps = np.array(stamps, dtype=np.int64)
    ticks = int(round((stamps.max() - stamps.min()) / period)) + 1 if stamps.size else 0
    return {'joint_states_ticks_spanned': ticks,
            'joint_states_lost': ticks - int(stamps.size),
            'counts': counts,
            'pot_voltage_shortfall': {t: max(0, ticks - n - 1) for t, n in counts.items()
                                      if t.endswith('pot_voltage')}}


def run_one(executor, duration, publish_rate, workdir):
    out = Path(workdir) / f'validator_{executor}'
    sim = start('sim_node', 'publish_clock:=true', 'real_time_factor:=1.0',
                f'physics_rate:={float(max(publish_rate, 1000.0))}',
                f'publish_rate:={float(publish_rate)}', 'command_timeout:=0.0')
    validator = None
    try:
        time.sleep(1.0)
        validator = start('validator_node', f'output_dir:={out}', f'duration:={duration}',
                          f'executor:={executor}', 'write_figure:=false',
                          'startup_timeout:=30.0')
        lines = Lines(validator)
        process = psutil.Process(validator.pid)
        lines.wait_for('first message received', 60)
        begin_cpu = process.cpu_times()
        begin = time.monotonic()
        lines.wait_for('recording ended', duration * 3 + 60)
        end = time.monotonic()
        end_cpu = process.cpu_times()
        validator.wait(timeout=120)
    finally:
        for child in (validator, sim):
            if child is not None and child.poll() is None:
                child.send_signal(signal.SIGINT)
                try:
                    child.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    child.kill()
    wall = end - begin
    cpu = (end_cpu.user + end_cpu.system - begin_cpu.user - begin_cpu.system) / wall * 100
    report = json.loads((out / 'report.json').read_text())
    losses = bag_losses(out / 'bag', publish_rate)
    size = sum(p.stat().st_size for p in (out / 'bag').glob('*.mcap'))  # split files
    received = sum(losses['counts'].values())
    return {
        'executor': executor,
        'recording_wall_s': round(wall, 2),
        'validator_cpu_percent_of_one_core': round(cpu, 1),
        'messages_in_bag': received,
        'messages_per_s': round(received / wall, 1),
        'bag_MiB_per_minute': round(size / 2 ** 20 / wall * 60, 2),
        'simulator_ticks_per_wall_s': round(losses['joint_states_ticks_spanned'] / wall, 1),
        'lost_joint_states_by_stamp_grid': losses['joint_states_lost'],
        'pot_voltage_shortfall_vs_ticks': losses['pot_voltage_shortfall'],
        'lost_by_sequence_number': {t: v['lost'] for t, v in report['messages'].items()
                                    if v['received']} if executor == 'single' else 'n/a',
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    parser.add_argument('--duration', type=float, default=60.0, help='s of recording')
    parser.add_argument('--publish-rate', type=float, default=1000.0, help='Hz')
    parser.add_argument('--executors', nargs='+', default=['single', 'events'],
                        choices=['single', 'events'])
    args = parser.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory(prefix='bench_validator_') as workdir:
        for executor in args.executors:
            result = run_one(executor, args.duration, args.publish_rate, workdir)
            results.append(result)
            print(json.dumps(result, indent=2), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
