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
Speed of the offline simulation against two baselines measured in the same run.

``python bench/bench_model.py [--steps 1000000]`` prints steps/s of
- the package (``DiscreteModel.simulate``: exact ZOH, end stops, runs of constant input as
  one product of a precomputed stack of step-map powers),
- a plain per-step numpy loop of the same discrete model (``x = Ad x + Bd u + Fd``, no stops),
- a per-step ``scipy.integrate.solve_ivp`` loop (RK45 over each step),
and the CSV writing rate on its own.  Ratios are within this run (the machine is shared).
"""

import argparse
import io
import os
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # as the package does, before numpy

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from transelevator_ros.core.discrete import DiscreteModel  # noqa: E402
from transelevator_ros.core.model import TranselevatorModel  # noqa: E402
from transelevator_ros.tools.simulate import Run, write_csv  # noqa: E402

DT = 1e-3


def best_rate(function, steps, repeats):
    """Best steps/s of ``function()`` over ``repeats`` runs."""
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        best = max(best, steps / (time.perf_counter() - start))
    return best


def paper_like_inputs(steps):
    """Return the paper's 14 10 4 V, reversed every 2 s so the axes hit and leave stops."""
    inputs = np.tile([14.0, 10.0, 4.0], (steps, 1))
    sign = np.where((np.arange(steps) // 2000) % 2 == 0, 1.0, -1.0)
    return inputs * sign[:, None]


def count_event_steps(model, x0, inputs):
    """Count the (axis, step) pairs that went through the event solver in a run."""
    discrete = DiscreteModel(model, DT)
    calls = []
    solver = discrete._axis_event_step

    def counted(*args):
        calls.append(args[0])
        return solver(*args)
    discrete._axis_event_step = counted
    discrete.simulate(x0, inputs)
    return len(calls)


def main():
    """Run the benchmark and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--steps', type=int, default=1_000_000)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT)
    x0 = model.initial_state((0.1, 0.0, 0.05))
    inputs = paper_like_inputs(args.steps)
    constant = np.tile([14.0, 10.0, 4.0], (args.steps, 1))
    discrete.simulate(x0, inputs[:5000])   # warm the caches of step-map powers

    package = best_rate(lambda: discrete.simulate(x0, inputs), args.steps, args.repeats)
    paper = best_rate(lambda: discrete.simulate(x0, constant), args.steps, args.repeats)

    loop_steps = min(args.steps, 200_000)
    ad, bd, fd = discrete.Ad.copy(), discrete.Bd.copy(), discrete.Fd.copy()

    def numpy_loop():
        x = x0.copy()
        for k in range(loop_steps):
            x = ad @ x + bd @ inputs[k] + fd
        return x
    loop = best_rate(numpy_loop, loop_steps, args.repeats)

    ivp_steps = min(args.steps, 2_000)

    def ivp_loop():
        x = x0.copy()
        for k in range(ivp_steps):
            x = solve_ivp(model.dynamics, (k * DT, (k + 1) * DT), x, args=(inputs[k],),
                          rtol=1e-8, atol=1e-10).y[:, -1]
        return x
    ivp = best_rate(ivp_loop, ivp_steps, 1)

    csv_steps = min(args.steps, 200_000)
    states = discrete.simulate(x0, inputs[:csv_steps])
    applied = np.vstack((inputs[:csv_steps], inputs[csv_steps - 1]))
    result = Run(np.arange(csv_steps + 1) * DT, applied, states, model.output(states))
    csv_rate = best_rate(lambda: write_csv(result, io.StringIO()), csv_steps + 1, 1)

    print(f'3-axis runs, dt = {DT} s, {args.steps} steps, best of {args.repeats}')
    print(f'{"method":<52}{"steps/s":>14}{"x numpy loop":>14}')
    reversed_events, paper_events = (count_event_steps(model, x0, u) for u in (inputs, constant))
    rows = [
        (f'package, inputs reversed every 2 s ({reversed_events} event steps)', package),
        (f'package, paper experiment 14 10 4 V ({paper_events} event steps)', paper),
        ('plain per-step numpy loop of Ad, Bd, Fd (no stops)', loop),
        ('per-step solve_ivp loop (RK45, rtol 1e-8)', ivp),
    ]
    for name, rate in rows:
        print(f'{name:<52}{rate:>14,.0f}{rate / loop:>14.1f}')
    print(f'{"CSV writing (%.17g, 16 columns), rows/s":<52}{csv_rate:>14,.0f}')
    worst = min(package, paper)
    print(f'targets: >= 1e6 steps/s -> {"met" if worst >= 1e6 else "MISSED"}; '
          f'>= 10x numpy loop -> {"met" if worst >= 10 * loop else "MISSED"} '
          f'(worst case {worst / loop:.1f}x)')


if __name__ == '__main__':
    main()
