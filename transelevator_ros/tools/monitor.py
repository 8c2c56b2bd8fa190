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
Offline fault monitor: ``transelevator monitor BAG`` runs the shadow monitor over a recording.

Reads the applied voltages and the pot voltages of a rosbag2 bag (the validator's, or any with
``applied_voltages`` and ``pot_voltages``), a bag file (.mcap, .db3) or a CSV
``t,U1,U2,U3,Y1,Y2,Y3`` (what ``transelevator simulate`` writes), runs
:class:`~transelevator_ros.core.monitor.ShadowMonitor` with the machine of a params file
(never its ``faults``: the monitor is told only what a real crane's owner knows), and prints
each detection with its time.  Exit status 0, or 2 with one line on malformed input.
"""

import argparse
import sys
from typing import Optional, Sequence

import numpy as np

from ..core.model import TranselevatorModel
from ..core.monitor import MonitorSettings, ShadowMonitor
from ..core.recording_io import read_recording, RecordingError
from ..core.settings import ConfigError, load_params_file, SIM_SETTINGS

BATCH = 5000
"""Samples fed to the monitor at once."""


def monitor_recording(recording, model: TranselevatorModel,
                      settings: MonitorSettings) -> ShadowMonitor:
    """Run the monitor over a :class:`~transelevator_ros.core.recording_io.Recording`."""
    ratio = recording.dt * settings.physics_rate
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise RecordingError(f'{recording.source}: its grid step {recording.dt:g} s is not a '
                             f'whole number of physics steps of {1 / settings.physics_rate:g} s')
    per = int(round(ratio))
    monitor = ShadowMonitor(model, settings)
    u = recording.u
    changes = np.flatnonzero(np.any(np.diff(u, axis=0) != 0.0, axis=1)) + 1
    for k in np.concatenate([[0], changes]) if len(u) else []:
        monitor.add_input(int(k) * per, u[k])
    steps = recording.obs_index * per
    for k in range(0, len(steps), BATCH):
        monitor.feed(steps[k:k + BATCH], recording.y[k:k + BATCH])
    return monitor


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``monitor``."""
    parser = argparse.ArgumentParser(
        prog='transelevator monitor',
        description='Shadow-mode fault monitor over a recording (docs/faults.md): prints '
        'each detection (axis, suspected kind, magnitude, onset) with its time.')
    parser.add_argument('recording', metavar='BAG',
                        help='rosbag2 directory, .mcap/.db3 file or CSV t,U1..U3,Y1..Y3')
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='sim_node parameter file of the machine (default Table 1); its '
                        'sensor_noise_std, adc_bits and physics_rate apply; faults are ignored')
    parser.add_argument('--namespace', default='', help="the crane's namespace in the bag")
    parser.add_argument('--noise-std', type=float, help='sensor noise std, V (default: the '
                        "params file's sensor_noise_std)")
    parser.add_argument('--model-error-std', type=float, default=0.0,
                        help='allowance for model error, V, added to the noise (default 0)')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the monitor over a recording; return 0, or 2 on malformed input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        params, output_map, flat = load_params_file(args.params)
        rate = float(flat.get('physics_rate', SIM_SETTINGS['physics_rate'].default))
        noise = args.noise_std if args.noise_std is not None else float(
            flat.get('sensor_noise_std', SIM_SETTINGS['sensor_noise_std'].default))
        if not np.isfinite(noise) or noise < 0.0 or not np.isfinite(args.model_error_std) \
                or args.model_error_std < 0.0:
            raise ConfigError('--noise-std and --model-error-std must be finite and >= 0 V')
        settings = MonitorSettings(noise_std=noise, physics_rate=rate,
                                   adc_bits=int(flat.get('adc_bits', 0)),
                                   model_error_std=args.model_error_std)
        recording = read_recording(args.recording, args.namespace, 1.0 / rate)
        monitor = monitor_recording(recording, TranselevatorModel(params, output_map),
                                    settings)
    except (ConfigError, RecordingError) as exc:
        parser.exit(2, f'monitor: error: {exc}\n')
    span = recording.times[-1] - recording.times[0]
    found = sorted((d for d in monitor.detections if d is not None), key=lambda d: d.detected)
    for detection in found:
        print(f't = {recording.t0 + detection.detected:.3f} s  {detection.describe()}')
    if not found:
        print(f'no fault detected over {span:.3f} s ({len(recording.y)} samples)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
