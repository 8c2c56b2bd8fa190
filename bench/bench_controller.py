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
Benchmark of the reference controller: the storage cycle against the minimum-time bound.

Run from the source tree: ``python bench/bench_controller.py [--payload 5] [--skip-ros]``.

1. In process (:class:`~transelevator_ros.core.closed_loop.ClosedLoop`, sim_node's own
   simulation and sensor core), the cycle of :mod:`transelevator_ros.core.cycle` with the
   default sensor and with ``sensor_noise_std`` = 5 mV: per leg its time, its bound (the
   analysis's :func:`~transelevator_ros.core.min_time.minimum_time`, the baseline), their
   ratio, the final error of every axis (true position averaged over 0.5 s after the goal
   is reported reached), the fastest arrival at a stop; the observer's position and
   velocity RMSE against the true state over the whole cycle.
2. The same at publish (= control) rates of 100, 250, 500 and 1000 Hz, with 5 mV.
3. Over DDS, paced in real time at 250, 500 and 1000 Hz (5 mV): one goal, its final error
   and the CPU of controller_node and sim_node in % of one core.
4. Over DDS, as separate processes: sim_node in lockstep at 1 kHz, controller_node,
   storage_cycle, with the default sensor and with 5 mV; the cycle's report and the CPU
   time of controller_node and sim_node per simulated second (what real time at that rate
   needs, in % of one core), with the wall time of the run.
5. ``--delays`` (in process, 5 mV): per publish rate, the largest constant command delay
   (whole physics steps of 1 ms) with which the storage cycle still completes, and what
   happens one step beyond it: the guarded controller's abort (its reason, the stops met),
   and the same delay with the guard off (``late_samples`` huge, no path tolerance).
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

from bench_common import isolate
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from transelevator_ros.core.closed_loop import ClosedLoop, LoopConfig  # noqa: E402
from transelevator_ros.core.cycle import CycleSpec, run_cycle, stops_met  # noqa: E402
from transelevator_ros.core.servo import ServoSettings  # noqa: E402

NOISE = 0.005

SLAMMED = 0.02
"""m/s: a stop met faster than this (twice the creep speed) was not seated, it was struck."""


def print_legs(legs, total, bound):
    """Print a cycle's legs and totals."""
    for leg in legs:
        error = ' '.join(f'{e * 1e3:+.3f}' for e in leg['final_error_m'])
        contact = leg.get('contact_speed')
        extra = f'  stop reached at {contact * 1e3:5.1f} mm/s' if contact else ''
        print(f'    {leg["leg"]:9s} {leg["time"]:8.4f} s  bound {leg["bound"]:8.4f} s  ratio '
              f'{leg["ratio"]:6.3f}  final error x z y {error} mm{extra}')
    print(f'    cycle {total:.4f} s, sum of the leg bounds {bound:.4f} s, ratio '
          f'{total / bound:.4f}')


def in_process(noise: float, payload: float, rate: float = 1000.0, show: bool = True):
    """Run the cycle in process; return (worst |final error| m, ratio, RMSEs)."""
    loop = ClosedLoop(config=LoopConfig(publish_rate=rate, sensor_noise_std=noise, seed=1))
    started = time.process_time()
    results = run_cycle(loop, CycleSpec(payload=payload), dwell=0.5)
    cpu = time.process_time() - started
    legs = [{'leg': r.name, 'time': r.time, 'bound': r.bound, 'ratio': r.ratio,
             'final_error_m': r.final_error, 'contact_speed': r.contact_speed}
            for r in results]
    total, bound = sum(r.time for r in results), sum(r.bound for r in results)
    record = loop.record()
    position = np.sqrt(np.mean((record.estimate[:, :3] - record.state[:, 0::3]) ** 2, axis=0))
    velocity = np.sqrt(np.mean((record.estimate[:, 3:] - record.state[:, 1::3]) ** 2, axis=0))
    worst = max(abs(e) for r in results for e in r.final_error)
    if show:
        print_legs(legs, total, bound)
        print(f'    fastest arrival at a stop {max(r.contact_speed for r in results) * 1e3:.1f} '
              f'mm/s; observer RMSE over the cycle: position x z y '
              + ' '.join(f'{v * 1e3:.4f}' for v in position) + ' mm, velocity '
              + ' '.join(f'{v * 1e3:.3f}' for v in velocity) + ' mm/s')
        print(f'    {record.time[-1]:.1f} s simulated in {cpu:.1f} s of CPU')
    return worst, total / bound, position, velocity


def delayed_cycle(rate: float, steps: int, payload: float, guarded: bool = True):
    """Run the cycle with commands acting ``steps`` ms late; return (outcome, stops met)."""
    settings = None if guarded else ServoSettings(late_samples=10 ** 9,
                                                  path_tolerance=(0.0, 0.0, 0.0))
    loop = ClosedLoop(config=LoopConfig(publish_rate=rate, sensor_noise_std=NOISE, seed=1,
                                        delay_steps=steps), settings=settings)
    try:
        results = run_cycle(loop, CycleSpec(payload=payload), dwell=0.5, timeout=30.0)
        worst = max(abs(e) for r in results for e in r.final_error)
        outcome = f'completes, worst final error {worst * 1e3:.3f} mm'
    except RuntimeError as exc:
        outcome = str(exc)
        loop.run_for(1.0)
    states = loop.record().state
    met = [abs(states[row - 1, 3 * k + 1]) for k, _, row in
           stops_met(states, loop.plant_model.upper_bounds)]
    return outcome, [v for v in met if v > SLAMMED], loop


def delays(payload: float, rates=(100.0, 250.0, 500.0, 1000.0)) -> None:
    """Section 5: the largest command delay per rate, and what happens beyond it."""
    print(f'  command delay, in process, {NOISE * 1e3:g} mV: rate, delay margins x z y and '
          'the delay limit (0 kg), the largest delay that completes, one step beyond')
    for rate in rates:
        steps, last = 0, None
        while True:
            outcome, met, loop = delayed_cycle(rate, steps, payload)
            if not outcome.startswith('completes'):
                break
            last = (steps, outcome, met)
            steps += 1
        c = loop.controller
        margins = ' '.join(f'{s.delay_margin * 1e3:.2f}' for s in c.servos)
        print(f'    {rate:6g} Hz  margins {margins} ms, limit '
              f'{c.settings.delay_share * min(s.delay_margin for s in c.servos) * 1e3:.2f} ms')
        if last is not None:
            print(f'      {last[0]} ms: {last[1]}; stops struck (> {SLAMMED * 1e3:g} mm/s): '
                  f'{len(last[2])}')
        print(f'      {steps} ms, guarded: {outcome}; stops struck: {len(met)}')
        for beyond in (steps, 2 * steps):
            outcome, met, _ = delayed_cycle(rate, beyond, payload, guarded=False)
            print(f'      {beyond} ms, unguarded: {outcome}; stops struck {len(met)}'
                  + (f', fastest {max(met):.3f} m/s' if met else ''))


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    import psutil
    times = psutil.Process(pid).cpu_times()
    return times.user + times.system


def over_dds(noise: float, payload: float) -> None:
    """Run sim_node, controller_node and storage_cycle as processes; print the report."""
    env = dict(os.environ, PYTHONUNBUFFERED='1', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    python = sys.executable
    sim = subprocess.Popen([python, '-m', 'transelevator_ros.nodes.sim_node', '--executor',
                            'events', '--ros-args',
                            '-p', 'lockstep:=true', '-p', 'publish_rate:=1000.0',
                            '-p', f'sensor_noise_std:={noise}'], env=env, cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    controller = subprocess.Popen([python, '-m', 'transelevator_ros.nodes.controller_node'],
                                  env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
    report_file = Path(tempfile.mkdtemp()) / 'cycle.json'
    try:
        start_wall = time.monotonic()
        before = {p.pid: cpu_seconds(p.pid) for p in (sim, controller)}
        cycle = subprocess.run([python, '-m', 'transelevator_ros.nodes.storage_cycle',
                                '--payload', str(payload), '--json', str(report_file)],
                               env=env, cwd=ROOT, capture_output=True, text=True, timeout=7200)
        wall = time.monotonic() - start_wall
        used = {p.pid: cpu_seconds(p.pid) - before[p.pid] for p in (sim, controller)}
    finally:
        for process in (controller, sim):
            process.send_signal(2)
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
    if cycle.returncode != 0:
        print(f'    storage_cycle failed ({cycle.returncode}): {cycle.stderr[-500:]}')
        return
    report = json.loads(report_file.read_text())
    print_legs(report['legs'], report['total'], report['bound'])
    simulated = report['total'] + 0.5 * len(report['legs'])
    print(f'    exit status 0; {wall:.0f} s of wall time for about {simulated:.0f} s simulated')
    for name, process in (('controller_node', controller), ('sim_node', sim)):
        print(f'    {name}: {used[process.pid]:.1f} s of CPU = '
              f'{100 * used[process.pid] / simulated:.0f} % of one core per simulated '
              f'second at 1 kHz')


def paced(rate: float, noise: float) -> None:
    """Real time (real_time_factor 1) at ``rate``: one goal, final error, CPU per second."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from transelevator_ros.nodes.qos import lossless_qos

    env = dict(os.environ, PYTHONUNBUFFERED='1')
    python = sys.executable
    sim = subprocess.Popen([python, '-m', 'transelevator_ros.nodes.sim_node', '--executor',
                            'events', '--ros-args', '-p', f'publish_rate:={rate}',
                            '-p', f'sensor_noise_std:={noise}'], env=env, cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    controller = subprocess.Popen([python, '-m', 'transelevator_ros.nodes.controller_node'],
                                  env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
    target = np.array([0.05, 0.12, 0.08])
    rclpy.init()
    node = Node('bench_paced')
    joints = {}
    node.create_subscription(JointState, 'joint_states', lambda m: joints.__setitem__(
        m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, np.array(m.position)),
        lossless_qos())
    goals = node.create_publisher(JointTrajectory, 'joint_trajectory', 10)

    def spin_until(predicate, limit=120.0):
        deadline = time.monotonic() + limit
        while not predicate() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        return predicate()
    try:
        ok = spin_until(lambda: goals.get_subscription_count() > 0 and len(joints) > rate * 3)
        start = max(joints)
        before = {p.pid: cpu_seconds(p.pid) for p in (sim, controller)}
        message = JointTrajectory(joint_names=['x_travel', 'z_lift', 'y_fork'])
        message.points = [JointTrajectoryPoint(positions=[float(q) for q in target])]
        goals.publish(message)
        ok = ok and spin_until(lambda: max(joints) > start + 4.0)
        used = {p.pid: cpu_seconds(p.pid) - before[p.pid] for p in (sim, controller)}
        span = max(joints) - start
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for process in (controller, sim):
            process.send_signal(2)
            process.wait(timeout=30)
    held = np.array([q for t, q in joints.items() if t > start + 3.5])
    error = np.abs(held.mean(axis=0) - target) if ok and held.size else [float('nan')] * 3
    print(f'    {rate:6g} Hz  final error x z y ' + ' '.join(f'{e * 1e3:.3f}' for e in error)
          + f' mm; CPU per second: controller_node {100 * used[controller.pid] / span:.0f} %, '
          f'sim_node {100 * used[sim.pid] / span:.0f} % of one core')


def main() -> int:
    """Run the benchmark sections."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--payload', type=float, default=5.0, help='load of the cycle (kg)')
    parser.add_argument('--skip-ros', action='store_true', help='only the in-process part')
    parser.add_argument('--skip-process', action='store_true', help='skip the in-process part')
    parser.add_argument('--paced-only', action='store_true', help='over DDS: only paced runs')
    parser.add_argument('--delays', type=float, nargs='*', help='only section 5 at these '
                        'rates (Hz; none: 100 250 500 1000): the largest command delay')
    options = parser.parse_args()
    if options.delays is not None:
        delays(options.payload, options.delays or (100.0, 250.0, 500.0, 1000.0))
        return 0
    print(f'storage cycle (shelf at x 0.30 m, z 0.20 m, fork 0.20 m, lift 0.03 m, '
          f'{options.payload:g} kg), bound = minimum_time of core.min_time per leg')
    if not options.skip_process:
        for noise in (0.0, NOISE):
            print(f'  in process, 1 kHz, sensor_noise_std {noise * 1e3:g} mV:')
            in_process(noise, options.payload)
        print(f'  control rate, in process, {NOISE * 1e3:g} mV: rate  worst final error  ratio'
              '  observer position RMSE x z y (mm)')
        for rate in (100.0, 250.0, 500.0, 1000.0):
            worst, ratio, position, _ = in_process(NOISE, options.payload, rate, show=False)
            print(f'    {rate:6g} Hz  {worst * 1e3:.3f} mm  {ratio:.4f}  '
                  + ' '.join(f'{v * 1e3:.4f}' for v in position))
    if options.skip_ros:
        return 0
    domain = isolate()
    print(f'  paced, real time, both nodes on the EventsExecutor, {NOISE * 1e3:g} mV, one goal '
          '(0.05, 0.12, 0.08) m from home, error averaged over 0.5 s after 3.5 s:')
    for rate in (250.0, 500.0, 1000.0):
        paced(rate, NOISE)
    if options.paced_only:
        return 0
    for noise in (0.0, NOISE):
        print(f'  over DDS (domain {domain}), lockstep 1 kHz, sensor_noise_std '
              f'{noise * 1e3:g} mV:')
        over_dds(noise, options.payload)
    return 0


if __name__ == '__main__':
    sys.exit(main())
