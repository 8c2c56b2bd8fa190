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
Offline simulator: the same machine as sim_node without a ROS graph, writing the trajectory.

Usage: ``transelevator simulate --voltages 14 10 4 --duration 5 --output run.csv`` (the
paper's experiment is the default input), or ``--inputs FILE.csv`` with columns
``t,U1,U2,U3`` whose rows hold until the next row's time.  The actuator's voltage limit and
the sensor's noise and ADC are those of the params file (sim_node's parameters) unless given
on the command line, so that ``simulate`` and ``sim_node`` are one machine.  The output's
suffix picks the format (:mod:`transelevator_ros.tools.output_formats`); without
``--output``, CSV goes to stdout.  Malformed input exits with status 2 and one line, and
nothing is written.
"""

import argparse
import math
import sys
from typing import NamedTuple, Optional, Sequence

import numpy as np

from .output_formats import (FORMATS, OUTPUT_COLUMNS, output_format, OutputError, write_csv,
                             write_output)
from ..core.discrete import DiscreteModel
from ..core.faulted_machine import FaultedPlant, FaultySensor
from ..core.faults import Fault, FaultError, FaultSchedule, parse_faults, read_faults_file
from ..core.files import read_time_table
from ..core.model import ModelError, TranselevatorModel
from ..core.outdir import check_new_files, OutputDirError, OVERWRITE_FLAG
from ..core.pacing import PublishGrid
from ..core.paper import EXPERIMENT_INPUTS as PAPER_INPUT_VOLTAGES
from ..core.sensor import PotSensor, SensorError
from ..core.settings import ConfigError, load_params_file, SIM_SETTINGS
from ..core.simulation import (check_voltage_limit, clamp_voltages, DEFAULT_VOLTAGE_LIMIT,
                               SimulationError)

__all__ = ['OUTPUT_COLUMNS', 'main', 'run', 'write_csv']
INPUT_COLUMNS = ('t', 'U1', 'U2', 'U3')
TIME_TOLERANCE = 1e-9
"""Fraction of a step by which a schedule time may miss a step time and still count on it."""


class InputError(ValueError):
    """A malformed command line or input file (one line: what and where)."""


class InputSchedule(NamedTuple):
    """Piecewise-constant voltages: ``voltages[j]`` holds from ``times[j]`` on."""

    times: np.ndarray
    voltages: np.ndarray

    def per_step(self, steps: int, dt: float) -> np.ndarray:
        """Voltages applied from each step time k*dt, k = 0..steps-1: array (steps, 3)."""
        step_times = np.arange(steps) * dt + TIME_TOLERANCE * dt
        rows = np.searchsorted(self.times, step_times, side='right') - 1
        return self.voltages[np.maximum(rows, 0)]


def constant_schedule(voltages: Sequence[float]) -> InputSchedule:
    """Schedule holding ``voltages`` for all time."""
    values = np.asarray(voltages, dtype=float).reshape(1, 3)
    if not np.all(np.isfinite(values)):
        raise InputError(f'--voltages must be finite, got {values[0].tolist()}')
    return InputSchedule(np.array([0.0]), values)


def read_input_schedule(path: str) -> InputSchedule:
    """
    Read a ``t,U1,U2,U3`` CSV (header required, extra columns ignored).

    :raises InputError: unreadable file, missing column, non-numeric or non-finite cell,
        times not strictly increasing, first time after 0, no rows
    """
    table = read_time_table(path, INPUT_COLUMNS, InputError)
    if table[0, 0] > 0.0:
        raise InputError(f'{path} line 2: the first time must be <= 0 (voltages from t = 0 '
                         f'on), got {table[0, 0]!r}')
    return InputSchedule(table[:, 0], table[:, 1:])


class Run(NamedTuple):
    """Result of an offline run: times, per-step inputs, states and outputs."""

    times: np.ndarray
    inputs: np.ndarray
    states: np.ndarray
    outputs: np.ndarray


def step_count(duration: float, dt: float) -> int:
    """Return the number of steps of ``dt`` in ``duration``; raise if not a whole number."""
    if not math.isfinite(duration) or duration < 0.0:
        raise InputError(f'--duration must be a finite number >= 0, got {duration!r}')
    if not math.isfinite(dt) or dt <= 0.0 or dt > 1.0:
        raise InputError(f'--dt must be in (0, 1] s, got {dt!r}')
    steps = round(duration / dt)
    if abs(steps * dt - duration) > TIME_TOLERANCE * max(dt, 1.0):
        raise InputError(f'--duration {duration!r} is not a whole number of steps of {dt!r}')
    return int(steps)


class Machine(NamedTuple):
    """The actuator and sensor settings of a run (the same as sim_node's parameters)."""

    voltage_limit: Sequence[float] = DEFAULT_VOLTAGE_LIMIT
    noise_std: float = 0.0
    adc_bits: int = 0
    seed: int = 0


def output_rows(steps: int, dt: float, output_rate: Optional[float]) -> np.ndarray:
    """Step indices of the output grid: every step, or every 1/output_rate s (sim_node's)."""
    if output_rate is None:
        return np.arange(steps + 1)
    if not math.isfinite(output_rate) or output_rate <= 0.0 or output_rate * dt > 1.0 + 1e-12:
        raise InputError(f'--output-rate must be in (0, 1/dt] Hz, got {output_rate!r}')
    grid = PublishGrid(1.0 / dt, output_rate)
    return np.array(grid.due_until(steps))


def run(model: TranselevatorModel, schedule: InputSchedule, duration: float, dt: float,
        initial_position=(0.0, 0.0, 0.0), machine: Machine = Machine(),
        output_rate: Optional[float] = None, faults: Sequence[Fault] = ()) -> Run:
    """
    Simulate ``schedule`` for ``duration`` s from rest at ``initial_position``.

    The inputs go through the actuator's voltage limit and the outputs through the sensor
    (noise, ADC) exactly as in sim_node: one noise draw per row of the output grid.
    ``faults`` (docs/faults.md) change the machine and the readings as sim_node's parameter
    ``faults`` does, on the step grid of ``dt``.
    """
    steps = step_count(duration, dt)
    try:
        x0 = model.initial_state(initial_position)
        sensor = PotSensor(model, machine.noise_std, machine.adc_bits, machine.seed)
        limits = check_voltage_limit(machine.voltage_limit)
    except (ModelError, SensorError, SimulationError) as exc:
        raise InputError(str(exc)) from None
    rows = output_rows(steps, dt, output_rate)
    inputs = clamp_voltages(schedule.per_step(steps + 1, dt), limits)
    if not faults:
        states = DiscreteModel(model, dt).simulate(x0, inputs[:-1])[rows]
        return Run(rows * dt, inputs[rows], states, sensor.read(states))
    fault_schedule = FaultSchedule(faults, 1.0 / dt)
    states = FaultedPlant(model, fault_schedule, dt).simulate(x0, inputs[:-1])[rows]
    readings = FaultySensor(sensor, fault_schedule, model).read(states, rows)
    return Run(rows * dt, inputs[rows], states, readings)


def machine_from(flat, args) -> Machine:
    """Return the run's machine: command-line options first, then the params file's."""
    def pick(option, name):
        return option if option is not None else flat.get(name, SIM_SETTINGS[name].default)
    return Machine(pick(args.voltage_limit, 'voltage_limit'),
                   float(pick(args.noise_std, 'sensor_noise_std')),
                   int(pick(args.adc_bits, 'adc_bits')), int(pick(args.seed, 'seed')))


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``simulate``."""
    parser = argparse.ArgumentParser(
        prog='transelevator simulate',
        description='Offline transelevator simulator (Rubio et al. 2014): writes '
        't,U1..U3,X1..X9,Y1..Y3, one row per step, in the format of the --output suffix.',
        epilog='output formats, chosen by the --output suffix:\n' + '\n'.join(
            f'  {suffix or "(none)":<7} {text}' for suffix, text in FORMATS.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--voltages', nargs=3, type=float, metavar=('U1', 'U2', 'U3'),
                        help="constant voltages, V (default: the paper's 14 10 4)")
    source.add_argument('--inputs', metavar='FILE.csv',
                        help="CSV t,U1,U2,U3; each row holds until the next row's time")
    parser.add_argument('--duration', type=float, default=10.0, help='s (default 10)')
    parser.add_argument('--dt', type=float, default=None,
                        help='step, s (default 1/physics_rate of the params file: 0.001)')
    parser.add_argument('--initial-position', nargs=3, type=float, default=None,
                        metavar=('X', 'Z', 'Y'),
                        help="m, at rest (default the params file's initial_position: 0 0 0)")
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='sim_node parameter file (default: config/transelevator.yaml, '
                        'Table 1); its voltage_limit, sensor and rate settings apply too')
    machine = parser.add_argument_group('actuator and sensor (default: the params file)')
    machine.add_argument('--voltage-limit', nargs=3, type=float, metavar=('V1', 'V2', 'V3'),
                         help='per-axis |U| limit, V (inputs beyond are clamped; default 24)')
    machine.add_argument('--noise-std', type=float, help='sensor noise std, V (default 0)')
    machine.add_argument('--adc-bits', type=int, help='ADC bits over 0..Vomax (default 0: off)')
    machine.add_argument('--seed', type=int, help='seed of the sensor noise (default 0)')
    parser.add_argument('--faults', metavar='FILE.yaml',
                        help='fault schedule (docs/faults.md: a YAML list of kind, axis, '
                        "start, end, magnitude); default: the params file's faults, if any")
    parser.add_argument('--output-rate', type=float, metavar='HZ',
                        help="one row every 1/HZ s (sim_node's publish_rate grid and noise "
                        'draws); default: every step')
    parser.add_argument('--output', metavar='PATH',
                        help='FILE.csv, .npz, .parquet, .mcap or a new DIRECTORY (rosbag2 bag); '
                        'default: CSV on stdout')
    parser.add_argument(OVERWRITE_FLAG, action='store_true',
                        help='replace an existing --output file (default: refuse)')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the offline simulator; return 0, or 2 on malformed input (one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        params, output_map, flat = load_params_file(args.params)
        model = TranselevatorModel(params, output_map)
        dt = args.dt if args.dt is not None else 1.0 / float(
            flat.get('physics_rate', SIM_SETTINGS['physics_rate'].default))
        position = args.initial_position if args.initial_position is not None else flat.get(
            'initial_position', SIM_SETTINGS['initial_position'].default)
        if args.inputs is not None:
            schedule = read_input_schedule(args.inputs)
        else:
            schedule = constant_schedule(args.voltages or PAPER_INPUT_VOLTAGES)
        if args.output:
            output_format(args.output)   # a bad path fails before the run
            check_new_files([args.output], args.overwrite)
        faults = read_faults_file(args.faults) if args.faults else parse_faults(
            flat.get('faults', '') or '')
        result = run(model, schedule, args.duration, dt, position, machine_from(flat, args),
                     args.output_rate, faults)
        if args.output:
            write_output(args.output, result, model)
        else:
            write_csv(result, sys.stdout.buffer)
            sys.stdout.flush()
    except (InputError, ConfigError, ModelError, OutputError, OutputDirError,
            FaultError) as exc:
        parser.exit(2, f'simulate: error: {exc}\n')
    except BrokenPipeError:
        sys.stderr.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
