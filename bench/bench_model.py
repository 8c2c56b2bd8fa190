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
Steps/s of the model core per input pattern, against baselines measured in the same run.

``python bench/bench_model.py [--steps 1000000] [--rounds 3]`` prints, for four input
patterns (the paper's constant 14 10 4 V; reversed every 2 s; random every 50 ms; changing
every step, a sine plus noise as a 1 kHz controller would send), the steps/s of
``DiscreteModel.simulate`` (exact ZOH with end stops) by its compiled kernel ("compiled",
the default where numba is installed) and by its numpy path ("numpy path",
``compiled=False``, the fallback without numba), and of three baselines on
the same inputs: a plain per-step numpy loop of ``x = Ad x + Bd u + Fd`` (no stops),
``scipy.signal.dlsim`` and, when installed, python-control's ``forced_response`` (both
without stops).  Each round measures everything once, in turn; the table gives the range
over rounds, and the ratios are taken within a round (the machine is shared).  The kernel's
one-time load in the process (importing numba, loading or compiling its machine code) is
timed apart, before the rounds, and the largest difference between the two paths' states
is printed per pattern.  Then: the cost of one short ``advance`` (1 to 256 steps at a held
input, what sim_node asks for) per path, and the prefix property of the default path (a
run of 1,999,999 steps is the first rows of one of 2,000,001, bit for bit, per pattern;
``--no-prefix`` skips it).

``python bench/bench_model.py --startup [--rounds 5]`` instead times sim_node from exec to
its first publish (measured inside the node: the parent's clock before the exec against the
child's at its first ``SampleOutputs.publish``), with numba's cache warm; ``--tree DIR``
runs the node from another source tree (a checkout before a change) in the same rounds.
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # as the package does, before numpy

import numpy as np  # noqa: E402
from scipy import signal  # noqa: E402

from transelevator_ros.core.discrete import DiscreteModel  # noqa: E402
from transelevator_ros.core.kernel_loader import compiled_failure, compiled_kernel  # noqa: E402
from transelevator_ros.core.model import TranselevatorModel  # noqa: E402

try:  # optional baseline
    import control  # noqa: E402
except ImportError:  # pragma: no cover - depends on the environment
    control = None

DT = 1e-3
SCALE = np.array([14.0, 10.0, 4.0])


def input_patterns(steps, seed=0):
    """Return the four patterns (name -> (steps, 3) volts)."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * DT
    sign = np.where((np.arange(steps) // 2000) % 2 == 0, 1.0, -1.0)
    blocks = -(-steps // 50)
    return {
        'paper 14 10 4 V constant': np.tile(SCALE, (steps, 1)),
        'reversed every 2 s': np.tile(SCALE, (steps, 1)) * sign[:, None],
        'random every 50 ms': np.repeat(rng.uniform(-1, 1, (blocks, 3)), 50, axis=0)[:steps]
        * SCALE,
        'changing every step': (np.sin(2 * np.pi * t / 4.0)[:, None]
                                + 0.2 * rng.uniform(-1, 1, (steps, 3))) * SCALE,
    }


def rate(function, steps):
    """Steps/s of one call of ``function()``."""
    start = time.perf_counter()
    function()
    return steps / (time.perf_counter() - start)


def baselines(discrete, x0, inputs, loop_steps, lib_steps):
    """Return {name: (function, steps)}: the numpy loop, dlsim and forced_response runs."""
    ad, bd, fd = discrete.Ad.copy(), discrete.Bd.copy(), discrete.Fd.copy()

    def numpy_loop():
        x = x0.copy()
        for k in range(loop_steps):
            x = ad @ x + bd @ inputs[k] + fd
        return x

    # gravity as a 4th input held at 1: x[k+1] = Ad x + [Bd Fd] [u; 1]
    b_aug = np.column_stack((bd, fd))
    u_aug = np.column_stack((inputs[:lib_steps], np.ones(lib_steps)))
    system = (ad, b_aug, np.eye(9), np.zeros((9, 4)), DT)

    def dlsim():
        return signal.dlsim(system, u_aug, x0=x0)

    runs = {'numpy loop': (numpy_loop, loop_steps), 'scipy.signal.dlsim': (dlsim, lib_steps)}
    if control is not None:
        sys_c = control.ss(ad, b_aug, np.eye(9), np.zeros((9, 4)), DT)
        times = np.arange(lib_steps) * DT

        def forced():
            return control.forced_response(sys_c, times, u_aug.T, X0=x0)
        runs['control.forced_response'] = (forced, lib_steps)
    return runs


def short_runs(model, x0, rounds):
    """Print the cost of one ``advance`` of 1..256 steps at a held input, per path."""
    u = np.array([3.0, 9.0, 1.0])
    print('one advance(x, u, n) at a held input, us per call (median of rounds):')
    for label, flag in (('compiled', True), ('numpy path', False)):
        discrete = DiscreteModel(model, DT, compiled=flag)
        row = []
        for n in (1, 10, 100, 256):
            discrete.advance(x0, u, n)
            costs = []
            for _ in range(rounds):
                start = time.perf_counter()
                for _ in range(200):
                    discrete.advance(x0, u, n)
                costs.append((time.perf_counter() - start) / 200 * 1e6)
            row.append(f'n={n}: {np.median(costs):.1f}')
        print(f'  {label:<26}' + ', '.join(row))


def prefix_property(model, x0):
    """Print, per pattern, whether 1,999,999 steps are the first rows of 2,000,001."""
    print('prefix property of the default path (1,999,999 steps vs the first of 2,000,001):')
    for name, inputs in input_patterns(2_000_001).items():
        inputs = np.ascontiguousarray(inputs)
        longer = DiscreteModel(model, DT).simulate(x0, inputs)
        shorter = DiscreteModel(model, DT).simulate(x0, inputs[:1_999_999])
        same = np.array_equal(shorter, longer[:2_000_000])
        print(f'  {name:<28}{"bit for bit" if same else "DIFFERENT"}')
        del longer, shorter


STARTUP_CHILD = """
import os, sys, time
start = float(os.environ['BENCH_EXEC_TIME'])
from transelevator_ros.nodes import sim_node, sim_outputs
publish = sim_outputs.SampleOutputs.publish
def first(self, *args, **kwargs):
    publish(self, *args, **kwargs)
    print(f'{time.time() - start:.3f}', flush=True)
    os._exit(0)
sim_outputs.SampleOutputs.publish = first
sim_node.main(['--ros-args', '-p', 'lockstep:=true'])
"""


def startup(rounds, trees):
    """Print sim_node's exec-to-first-publish per source tree (warm numba cache)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', '150')
    times = {tree: [] for tree in trees}
    for round_ in range(rounds + 1):   # round 0 warms numba's cache and the disk
        for tree in trees:
            child_env = dict(env, BENCH_EXEC_TIME=repr(time.time()))
            if tree != 'installed':
                child_env['PYTHONPATH'] = tree
            result = subprocess.run([sys.executable, '-c', STARTUP_CHILD], env=child_env,
                                    capture_output=True, text=True, timeout=300)
            if result.returncode != 0:
                raise SystemExit(f'sim_node from {tree} failed: {result.stderr[-2000:]}')
            if round_:
                times[tree].append(float(result.stdout.split()[-1]))
    load = os.getloadavg()[0]
    print(f'sim_node exec to first publish, warm numba cache, {rounds} rounds '
          f'(load average {load:.1f} on {os.cpu_count()} cores):')
    for tree, values in times.items():
        print(f'  {tree}: median {np.median(values):.2f} s (min {min(values):.2f}, '
              f'max {max(values):.2f})')


def main():
    """Run the benchmark and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--steps', type=int, default=1_000_000)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--no-prefix', action='store_true')
    parser.add_argument('--startup', action='store_true')
    parser.add_argument('--tree', action='append', default=[],
                        help='with --startup: also run sim_node from this source tree')
    args = parser.parse_args()
    if args.startup:
        startup(args.rounds, ['installed'] + [str(Path(t).resolve()) for t in args.tree])
        return
    model = TranselevatorModel()
    x0 = model.initial_state((0.1, 0.0, 0.05))
    patterns = input_patterns(args.steps)
    loop_steps = min(args.steps, 100_000)
    lib_steps = min(args.steps, 200_000)
    start = time.perf_counter()
    compiled = compiled_kernel() is not None
    load_s = time.perf_counter() - start
    results = {}   # (pattern, method) -> list of (steps/s, ratio to numpy loop, to dlsim)
    events = {}
    agreement = {}
    for _ in range(args.rounds):
        for name, inputs in patterns.items():
            runs, measured = {}, {}
            # tables are built inside the timing: a new model per run
            for method, flag in (('compiled', True), ('numpy path', False)):
                discrete = DiscreteModel(model, DT, compiled=flag)
                measured[method] = rate(
                    lambda: runs.__setitem__(method, discrete.simulate(x0, inputs)),
                    args.steps)
                if method == 'compiled':
                    events[name] = (discrete.event_steps,
                                    [runner.event_steps for runner in discrete._runners])
            error = np.abs(runs['compiled'] - runs['numpy path'])
            agreement[name] = [error[:, j::3].max() for j in range(3)]
            measured.update({label: rate(function, steps) for label, (function, steps)
                             in baselines(discrete, x0, inputs, loop_steps,
                                          lib_steps).items()})
            for method, value in measured.items():
                results.setdefault((name, method), []).append(
                    (value, value / measured['numpy loop'],
                     value / measured['scipy.signal.dlsim']))
    print(f'3-axis runs, dt = {DT} s, {args.steps} steps per pattern, {args.rounds} rounds '
          f'(ranges over rounds; ratios within a round)')
    if not compiled:
        raise SystemExit(f'the compiled kernel is not available: {compiled_failure()} '
                         f'(pip install numba)')
    print(f'compiled = DiscreteModel(compiled=True), the default, the kernel loaded once in '
          f'{load_s:.2f} s before the rounds; numpy path = compiled=False, the fallback')
    print(f'{"method":<28}{"steps/s":>24}{"x numpy loop":>16}{"x dlsim":>14}')
    worst = np.inf
    for (name, method), values in results.items():
        if method == 'compiled':
            total, per_axis = events[name]
            q, v, i = agreement[name]
            print(f'{name} ({total} event steps; x z y: {per_axis[0]}, {per_axis[1]}, '
                  f'{per_axis[2]}; compiled - numpy path: |q| {q:.1e} m, |v| {v:.1e} m/s, '
                  f'|i| {i:.1e} A)')
        values = np.array(values)
        low, high = values.min(axis=0), values.max(axis=0)
        print(f'  {method:<26}{low[0]:>11,.0f}-{high[0]:<12,.0f}{low[1]:>7.1f}-{high[1]:<8.1f}'
              f'{low[2]:>6.1f}-{high[2]:<7.1f}')
        if method == 'compiled':
            worst = min(worst, low[1])
    if control is None:
        print('(python-control not installed: pip install control for its baseline)')
    print(f'target >= 10x the numpy loop for every pattern: '
          f'{"met" if worst >= 10 else "MISSED"} (worst round {worst:.1f}x)')
    short_runs(model, x0, args.rounds)
    if not args.no_prefix:
        prefix_property(model, x0)


if __name__ == '__main__':
    main()
