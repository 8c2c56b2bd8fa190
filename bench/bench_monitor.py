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
The monitor's labelled fault suite: detection, isolation, delay, false alarms (docs/faults.md).

Every fault kind at two magnitudes on every axis it applies to, during motion and at rest,
simulated by the one machine (``transelevator simulate``'s :func:`run`) with 5 mV of sensor
noise, sampled at 100 Hz, and fed to :class:`ShadowMonitor` offline; then fault-free runs of
varied motion (piecewise-constant random voltages, stops included) for ``--hours`` simulated
hours.  Prints one row per kind and condition, and the false-alarm rate with its one-sided
95 % upper bound.  ``python bench/bench_monitor.py`` (``--quick`` for a smaller suite).
"""

import argparse
import math
import os
from pathlib import Path
import sys
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # before numpy, as the package does
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
from scipy.optimize import minimize_scalar  # noqa: E402
from scipy.stats import chi2  # noqa: E402

from transelevator_ros.core.faults import check_faults, KINDS  # noqa: E402
from transelevator_ros.core.model import TranselevatorModel  # noqa: E402
from transelevator_ros.core.monitor import MonitorSettings, ShadowMonitor  # noqa: E402
from transelevator_ros.core.params import AXES, TranselevatorParams  # noqa: E402
from transelevator_ros.tools.simulate import InputSchedule, Machine, run  # noqa: E402

NOISE = 0.005
RATE = 1000.0
SAMPLE = 100.0
AXIS_KINDS = ('torque_loss', 'winding_resistance', 'friction', 'driver_open', 'jam',
              'pot_offset', 'pot_gain', 'pot_noise', 'pot_stuck', 'pot_open')
MAGNITUDES = {'torque_loss': (0.7, 0.85), 'winding_resistance': (2.0, 1.5),
              'pot_offset': (0.05, 0.02), 'pot_gain': (1.05, 1.02), 'pot_noise': (0.02, 0.01)}
"""Two magnitudes per kind (friction: 2 and 0.5 times the axis's back-emf damping)."""


def holding_voltage(params: TranselevatorParams) -> float:
    """Return the voltage that holds the lift still, R m g / km (V)."""
    z = params.z
    return z.resistance * params.moved_mass(1) * params.gravity / z.torque_constant


def motion_schedule(params, duration, moving: bool) -> InputSchedule:
    """Square waves keeping every axis moving (or at rest: 0 V, the lift held)."""
    hold = holding_voltage(params)
    times = np.arange(0.0, duration, 1.0)
    rows = []
    for k, t in enumerate(times):
        sign = 1.0 if (k // 2) % 2 == 0 else -1.0
        if moving:
            rows.append((14.0 * sign, hold + 0.25 * sign, 1.5 * sign))
        else:
            rows.append((0.0, hold, 0.0))
    return InputSchedule(times, np.array(rows))


def varied_schedule(params, duration, rng) -> InputSchedule:
    """Piecewise-constant random voltages (0.2 to 3 s each), stops and rests included."""
    hold = holding_voltage(params)
    times, rows, t = [], [], 0.0
    while t < duration:
        times.append(t)
        choice = rng.random()
        lift = hold + rng.uniform(-0.5, 0.5) if choice < 0.7 else (
            0.0 if choice < 0.85 else rng.uniform(2.0, 10.0))
        rows.append((rng.uniform(-24.0, 24.0) * (rng.random() < 0.8), lift,
                     rng.uniform(-4.0, 4.0) * (rng.random() < 0.8)))
        t += rng.uniform(0.2, 3.0)
    return InputSchedule(np.array(times), np.array(rows))


def magnitudes(kind, axis, params):
    """Return the two magnitudes of ``kind`` on ``axis`` (None for a kind without one)."""
    if kind == 'friction':
        ax = params.axes[axis]
        natural = ax.torque_constant * ax.back_emf_constant * ax.transmission / ax.resistance
        return (round(2.0 * natural, 3), round(0.5 * natural, 3))
    if KINDS[kind] is None:
        return (None, None)
    return MAGNITUDES[kind]


def monitor_run(params, schedule, duration, faults, seed, start=(0.2, 0.14, 0.1)):
    """Simulate and monitor one run; return the monitor (its detections)."""
    model = TranselevatorModel(params)
    result = run(model, schedule, duration, 1.0 / RATE, start,
                 Machine(noise_std=NOISE, seed=seed), SAMPLE, check_faults(faults))
    monitor = ShadowMonitor(model, MonitorSettings(noise_std=NOISE, physics_rate=RATE))
    for t, u in zip(schedule.times, schedule.voltages):   # as run() applies them
        monitor.add_input(math.ceil(t * RATE - 1e-9), np.clip(u, -24.0, 24.0))
    steps = np.round(result.times * RATE).astype(np.int64)
    for k in range(0, len(steps), 2000):
        monitor.feed(steps[k:k + 2000], result.outputs[k:k + 2000])
    return monitor


def suite(quick: bool):
    """Yield (kind, condition, axis, magnitude, fault mapping, params, seed) of the suite."""
    seed = 100
    for kind in AXIS_KINDS + ('payload_drop',):
        for condition in ('motion', 'rest'):
            axes = (None,) if kind == 'payload_drop' else range(3)
            for axis in axes:
                if kind == 'payload_drop':
                    pairs = [(3.0, TranselevatorParams(payload_mass=3.0)),
                             (1.0, TranselevatorParams(payload_mass=1.0))]
                else:
                    pairs = [(m, TranselevatorParams())
                             for m in magnitudes(kind, axis, TranselevatorParams())]
                for magnitude, params in pairs[:1] if quick else pairs:
                    seed += 1
                    onset = 2.0 + (seed % 10) / 10.0
                    fault = {'kind': kind, 'start': onset}
                    if axis is not None:
                        fault['axis'] = AXES[axis]
                    spec = KINDS[kind]
                    if spec is not None:
                        fault[spec.key] = magnitude
                    yield kind, condition, axis, magnitude, fault, params, seed


def first_detection(monitor, onset):
    """Return the earliest detection (Detection or None) and whether one came before onset."""
    found = [d for d in monitor.detections if d is not None]
    early = any(d.detected < onset - 1e-9 for d in found)
    found = [d for d in found if d.detected >= onset - 1e-9]
    return (min(found, key=lambda d: d.detected) if found else None), early


def percentile(values, q):
    """Return the q-quantile of ``values`` (nearest rank), NaN if empty."""
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))]


def readings(params, condition, faults, seconds=4.5):
    """Return the noise-free pot voltages (n, 3) from 2 s on of a run with ``faults``."""
    result = run(TranselevatorModel(params), motion_schedule(params, seconds,
                                                             condition == 'motion'),
                 seconds, 1.0 / RATE, (0.2, 0.14, 0.1), Machine(), SAMPLE, check_faults(faults))
    return result.outputs[int(2.0 * SAMPLE):]


def separation(params, condition, one, other, low, high):
    """Return min over the other's magnitude of sum((y_one - y_other)^2) / sigma^2."""
    target = readings(params, condition, [one])
    spec = KINDS[other['kind']]

    def cost(value):
        return float(np.sum((target - readings(params, condition, [dict(
            other, **{spec.key: value})])) ** 2)) / NOISE ** 2
    fit = minimize_scalar(cost, bounds=(low, high), method='bounded',
                          options={'xatol': 1e-4 * (high - low)})
    return float(fit.fun), float(fit.x)


def fisher_section() -> None:
    """Print the computed reasons for the pairs grouped (docs/faults.md)."""
    params = TranselevatorParams()
    print('\n| pair | where | information or separation | reading |')
    print('|---|---|---|---|')
    healthy = readings(params, 'rest', [])
    for kind, key, value in (('torque_loss', 'factor', 0.7), ('friction', 'damping', 10.0),
                             ('winding_resistance', 'factor', 2.0)):
        for axis in ('x', 'y'):
            fault = {'kind': kind, 'axis': axis, 'start': 2.0, key: value}
            delta = readings(params, 'rest', [fault]) - healthy
            print(f'| {kind} at rest at 0 V | {axis} | sum (dy/sigma)^2 = '
                  f'{float(np.sum(delta ** 2)) / NOISE ** 2:.3g} | no output at all: the fault '
                  'acts through i and v, both 0 |')
    for condition in ('rest', 'motion'):
        value, fitted = separation(params, condition, {'kind': 'pot_gain', 'axis': 'x',
                                                       'start': 2.0, 'factor': 1.05},
                                   {'kind': 'pot_offset', 'axis': 'x', 'start': 2.0},
                                   -0.5, 0.5)
        print(f'| pot_gain 1.05 vs pot_offset | x {condition} | min separation {value:.3g} '
              f'(offset {fitted:.4g} V) | {"indistinguishable" if value < 1 else "apart"} |')
    for condition in ('rest', 'motion'):
        value, fitted = separation(params, condition, {'kind': 'torque_loss', 'axis': 'z',
                                                       'start': 2.0, 'factor': 0.7},
                                   {'kind': 'winding_resistance', 'axis': 'z', 'start': 2.0},
                                   0.5, 3.0)
        print(f'| torque_loss 0.7 vs winding_resistance | z {condition} | min separation '
              f'{value:.3g} (factor {fitted:.4g}) | '
              f'{"indistinguishable" if value < 1 else "apart"} |')


def main(argv=None) -> int:
    """Run the suite and the fault-free hours; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--hours', type=float, default=3.0, help='fault-free simulated hours')
    parser.add_argument('--quick', action='store_true', help='one magnitude per kind')
    args = parser.parse_args(argv)
    wall = time.perf_counter()
    rows = {}
    for kind, condition, axis, magnitude, fault, params, seed in suite(args.quick):
        duration = fault['start'] + 4.0
        monitor = monitor_run(params, motion_schedule(params, duration, condition == 'motion'),
                              duration, [fault], seed)
        found, early = first_detection(monitor, fault['start'])
        row = rows.setdefault((kind, condition), {'runs': 0, 'detected': 0, 'right': 0,
                                                  'delays': [], 'early': 0, 'wrong': []})
        row['runs'] += 1
        row['early'] += early
        if found is not None:
            row['detected'] += 1
            row['delays'].append(found.detected - fault['start'])
            right = found.kind == kind and (axis is None or found.axis == axis)
            row['right'] += right
            if not right:
                row['wrong'].append(f'{AXES[found.axis]}:{found.kind}')
        print(f'  {kind:18} {condition:6} {AXES[axis] if axis is not None else "-"} '
              f'{magnitude!s:>6}: ' + (found.describe() if found else 'not detected'),
              file=sys.stderr, flush=True)
    suite_wall = time.perf_counter() - wall
    print('\n| kind | condition | runs | detected | right kind and axis | delay median [s] | '
          'delay p90 [s] | alarms before onset | misisolated as |')
    print('|---|---|---|---|---|---|---|---|---|')
    for (kind, condition), row in rows.items():
        detected = row['detected']
        isolation = f'{row["right"]}/{detected}' if detected else '-'
        print(f'| {kind} | {condition} | {row["runs"]} | {detected}/{row["runs"]} | '
              f'{isolation} | {percentile(row["delays"], 0.5):.3f} | '
              f'{percentile(row["delays"], 0.9):.3f} | {row["early"]} | '
              f'{", ".join(sorted(set(row["wrong"]))) or "-"} |')
    total = sum(r['detected'] for r in rows.values())
    right = sum(r['right'] for r in rows.values())
    print(f'\nisolation over all detections: {right}/{total} = {right / max(total, 1):.1%}')
    # fault-free varied motion
    wall = time.perf_counter()
    rng = np.random.default_rng(7)
    run_seconds = 300.0
    runs = max(1, int(round(args.hours * 3600.0 / run_seconds)))
    alarms = 0
    for k in range(runs):
        params = TranselevatorParams(payload_mass=float(rng.choice([0.0, 0.0, 1.0, 3.0])))
        monitor = monitor_run(params, varied_schedule(params, run_seconds, rng), run_seconds,
                              [], 1000 + k, start=(rng.uniform(0, 0.45), rng.uniform(0, 0.29),
                                                   rng.uniform(0, 0.23)))
        found = [d for d in monitor.detections if d is not None]
        alarms += len(found)
        for d in found:
            print(f'  false alarm in fault-free run {k}: {d.describe()}', file=sys.stderr)
    hours = runs * run_seconds / 3600.0
    upper = chi2.ppf(0.95, 2 * (alarms + 1)) / 2.0 / hours
    print(f'\nfalse alarms: {alarms} in {hours:g} simulated hours of varied motion '
          f'({runs} runs of {run_seconds:g} s) = {alarms / hours:.3g} per hour; one-sided 95 % '
          f'upper bound {upper:.3g} per hour')
    fisher_section()
    print(f'wall time: suite {suite_wall:.0f} s, fault-free {time.perf_counter() - wall:.0f} s '
          f'(noise {NOISE * 1000:g} mV, samples {SAMPLE:g} Hz, physics {RATE:g} Hz)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
