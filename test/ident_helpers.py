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

"""Shared pieces of the identification tests and bench: perturbed rigs and their recordings."""

import numpy as np

from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import GLOBAL_FIELDS, TranselevatorParams
from transelevator_ros.core.recording_io import from_arrays
from transelevator_ros.core.sensor import PotSensor


def perturbed_params(seed: int, fraction: float = 0.3) -> TranselevatorParams:
    """Table 1 with every per-axis parameter scaled by a uniform factor in 1 +- fraction."""
    rng = np.random.default_rng(seed)
    table = TranselevatorParams()
    flat = {name: value * (1.0 + rng.uniform(-fraction, fraction))
            for name, value in table.to_flat().items() if name not in GLOBAL_FIELDS}
    return table.with_flat(flat)


def record(params: TranselevatorParams, u: np.ndarray, dt: float = 1e-3, noise_std=0.0,
           adc_bits=0, seed=0, initial_position=(0.0, 0.0, 0.0)):
    """Return (Recording, noise-free outputs) of ``params`` under per-step inputs ``u`` (N, 3)."""
    model = TranselevatorModel(params)
    states = DiscreteModel(model, dt).simulate(model.initial_state(initial_position), u)
    clean = model.output(states)
    readings = PotSensor(model, noise_std, adc_bits, seed).read(states)   # sim_node's sensor
    t = np.arange(u.shape[0] + 1) * dt
    return from_arrays(t, np.vstack((u, u[-1:])), readings, 'test rig'), clean
