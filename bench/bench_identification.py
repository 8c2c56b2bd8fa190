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
Accuracy and speed of the identification on perturbed rigs (issue 16's benchmarks).

``python bench/bench_identification.py [--rigs 5] [--duration 60]`` runs, per rig (every
Table-1 parameter scaled by a uniform factor in 1 +- 0.3; the default ``excite`` schedule):

1. noise-free recording: worst relative error of the identifiable combinations;
2. sensor_noise_std = 5 mV and a 12-bit ADC over 0..Vomax: per combination the estimate's
   error, its standard error (from the Jacobian), the Cramer-Rao bound at the truth, the
   ratios error/SE and SE/CRLB; e_y (eq. 52) after fitting against the noise floor (eq. 52
   of the readings against the noise-free outputs);
3. the time to identify all three axes (wall and CPU), beside the baseline of one
   DiscreteModel run of the same schedule, measured in the same run (the machine is shared;
   the model kernel's one-time load in the process is timed apart, before);
4. on x, the bound reached by the default excitation beside a 20 ms PRBS, the paper's
   experiment (14 V held) and a 1 s step schedule, on the nominal model.
"""

import argparse
import math
import os
from pathlib import Path
import sys
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # as the package does, before numpy

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))

from ident_helpers import perturbed_params, record  # noqa: E402
import numpy as np  # noqa: E402
from transelevator_ros.core.calibration import (axis_problem, combination_rows,  # noqa: E402
                                                e_y, identify)
from transelevator_ros.core.discrete import DiscreteModel  # noqa: E402
from transelevator_ros.core.excitation import AxisExcitation, design_schedule  # noqa: E402
from transelevator_ros.core.identifiability import (coefficients,  # noqa: E402
                                                    combination_value, identifiable)
from transelevator_ros.core.identification import AxisProblem, cramer_rao  # noqa: E402
from transelevator_ros.core.kernel_loader import compiled_failure, compiled_kernel  # noqa: E402
from transelevator_ros.core.model import TranselevatorModel  # noqa: E402
from transelevator_ros.core.params import AXES, TranselevatorParams  # noqa: E402

NOISE, ADC_BITS = 0.005, 12


def bound(recording, k, rig, sigma):
    """CRLB std (relative) of each identifiable combination of axis k at the truth."""
    fitted = axis_problem(recording, k, TranselevatorParams())
    true = coefficients(rig, k)
    problem = AxisProblem(fitted.data, true, fitted.free, None if fitted.fit_y0 else 0.0,
                          fitted.rails, fitted.plateau)
    x_true = problem.x0()
    if problem.fit_y0:
        x_true[-1] = 0.0
    cov = cramer_rao(problem, x_true, sigma)
    symbols = identifiable(k, rig.gravity, 'vmax' in fitted.free)
    rows = combination_rows(problem.free, problem.fit_y0, symbols)
    return dict(zip(symbols, np.sqrt(np.diag(rows @ cov @ rows.T))))


def noise_free(rig, schedule):
    """Worst relative error per axis on noise-free data."""
    recording, _ = record(rig, schedule.u)
    cal = identify(recording)
    worst = {}
    for name, result in cal.axes.items():
        k = AXES.index(name)
        worst[name] = max(abs(e.value / combination_value(s, rig, k) - 1.0)
                          for s, e in result.estimates.items())
    return worst


def noisy(rig, schedule, seed):
    """Rows (axis, symbol, error, SE, CRLB) and e_y after / noise floor, and the timings."""
    recording, clean = record(rig, schedule.u, noise_std=NOISE, adc_bits=ADC_BITS, seed=seed)
    wall, cpu = time.perf_counter(), time.process_time()
    cal = identify(recording)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    rows = []
    for name, result in cal.axes.items():
        k = AXES.index(name)
        crlb = bound(recording, k, rig, NOISE)
        for symbol, estimate in result.estimates.items():
            true = combination_value(symbol, rig, k)
            rows.append((name, symbol, estimate.value / true - 1.0,
                         estimate.standard_error / estimate.value, crlb[symbol],
                         (estimate.value - true) / estimate.standard_error))
    floor = e_y(recording, clean).rmse
    return rows, cal.e_y_after.rmse / floor, floor, wall, cpu


def x_bounds(duration):
    """CRLB on x (relative, per combination) for three schedules on the nominal model."""
    steps = int(round(duration / 1e-3))
    nominal = TranselevatorParams()
    designed = design_schedule(duration, seed=1).u
    prbs = design_schedule(duration, seed=1, excitations={
        'x': AxisExcitation('prbs', 24.0, 0.02, (1.0, 2.0))}).u
    paper = np.tile([14.0, 0.0, 0.0], (steps, 1))
    slow = design_schedule(duration, seed=1, excitations={
        'x': AxisExcitation('steps', 14.0, 1.0, (1.0, 2.0))}).u
    out = {}
    for label, u in (('default excite (steps 24 V every 30 ms)', designed),
                     ('PRBS 24 V, 20 ms bits', prbs),
                     ('paper experiment (14 V held)', paper),
                     ('steps 14 V every 1 s', slow)):
        recording, _ = record(nominal, u, noise_std=NOISE, adc_bits=ADC_BITS, seed=3)
        try:
            out[label] = bound(recording, 0, nominal, NOISE)
        except ValueError as exc:
            out[label] = str(exc)
    return out


def main():
    """Run the benchmark and print its tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--rigs', type=int, default=5)
    parser.add_argument('--duration', type=float, default=60.0)
    args = parser.parse_args()
    schedule = design_schedule(args.duration, seed=1)
    start = time.perf_counter()
    kernel = compiled_kernel()   # the process's one-time load, timed apart
    load = time.perf_counter() - start
    start = time.perf_counter()
    model = TranselevatorModel(perturbed_params(0))
    DiscreteModel(model, 1e-3).simulate(model.initial_state((0, 0, 0)), schedule.u)
    baseline = time.perf_counter() - start
    print(f'schedule: default excite, {args.duration:g} s at 1 kHz; baseline (one '
          f'DiscreteModel run of it): {baseline:.3f} s wall; the model kernel '
          + (f'loaded in {load:.2f} s before' if kernel is not None
             else f'not available ({compiled_failure()}): the numpy path'))
    print('\n1. noise-free, worst relative error of the identifiable combinations')
    for seed in range(args.rigs):
        worst = noise_free(perturbed_params(seed), schedule)
        print(f'  rig {seed}: ' + '  '.join(f'{a} {100 * v:.2e} %' for a, v in worst.items()))
    print(f'\n2. noise {1000 * NOISE:g} mV + {ADC_BITS}-bit ADC: error, SE, CRLB (relative, '
          '%), error/SE, SE/CRLB')
    timings, scores = [], []
    for seed in range(args.rigs):
        rows, ratio, floor, wall, cpu = noisy(perturbed_params(seed), schedule, 100 + seed)
        timings.append((wall, cpu))
        print(f'  rig {seed}: e_y after / noise floor = {ratio:.4f} (floor {floor:.5f} V); '
              f'identify {wall:.2f} s wall, {cpu:.2f} s CPU ({wall / baseline:.0f}x baseline)')
        scores += [(abs(z), se / crlb) for *_, se, crlb, z in rows]
        for name, symbol, error, se, crlb, z in rows:
            print(f'    {name} {symbol:5s} error {100 * error:+8.3f}  SE {100 * se:7.3f}  '
                  f'CRLB {100 * crlb:7.3f}  error/SE {z:+5.2f}  SE/CRLB {se / crlb:5.2f}')
    within = sum(z <= 3.0 for z, _ in scores)
    ratios = [r for _, r in scores]
    print(f'  {within} of {len(scores)} estimates within 3 SE of the truth; SE/CRLB from '
          f'{min(ratios):.2f} to {max(ratios):.2f}')
    walls, cpus = zip(*timings)
    print(f'\n3. identify (3 axes, {args.duration:g} s at 1 kHz): wall median '
          f'{np.median(walls):.2f} s (max {max(walls):.2f}), CPU median {np.median(cpus):.2f} s'
          f' (max {max(cpus):.2f}); load average {os.getloadavg()[0]:.1f} on '
          f'{os.cpu_count()} cores')
    print('\n4. x axis CRLB on the nominal model (relative, %)')
    for label, values in x_bounds(args.duration).items():
        text = values if isinstance(values, str) else '  '.join(
            f'{s} {100 * v:.2f}' for s, v in values.items() if math.isfinite(v))
        print(f'  {label}: {text}')


if __name__ == '__main__':
    main()
