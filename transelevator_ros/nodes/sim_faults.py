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
The simulator's faults (parameter ``faults``, docs/faults.md): the machine's and the sensor's.

The machine's faults live in the simulation core
(:meth:`~transelevator_ros.core.simulation.Simulation.set_faults`); the sensor's wrap the
node's :class:`~transelevator_ros.core.sensor.PotSensor`.  This class keeps the two together
so that sim_node (and each crane of a fleet) reads, resets and reports them in one place.
"""

from typing import Dict, Sequence

import numpy as np

from ..core.faulted_machine import active_summary, FaultySensor
from ..core.faults import Fault, FaultSchedule, SENSOR_KINDS
from ..core.model import TranselevatorModel
from ..core.sensor import PotSensor
from ..core.simulation import Simulation


class SimFaults:
    """
    The fault schedule of one simulated crane.

    :param core: the simulation; :param sensor: its healthy sensor
    """

    def __init__(self, core: Simulation, sensor: PotSensor):
        self.core = core
        self.sensor = sensor
        self.faulty_sensor = None

    def apply(self, faults: Sequence[Fault], model: TranselevatorModel) -> None:
        """Run the machine and the sensor under ``faults`` from the current step on."""
        self.core.set_faults(faults)
        self.faulty_sensor = FaultySensor(
            self.sensor, FaultSchedule(faults, self.core.physics_rate), model) if any(
            f.kind in SENSOR_KINDS for f in faults) else None

    def set_model(self, model: TranselevatorModel) -> None:
        """Use the output map of new told parameters."""
        if self.faulty_sensor is not None:
            self.faulty_sensor.set_model(model)

    def read(self, states: np.ndarray, steps: Sequence[int]) -> np.ndarray:
        """Return the readings of the samples ``states`` at ``steps`` (V)."""
        if self.faulty_sensor is None:
            return self.sensor.read(states)
        return self.faulty_sensor.read(states, steps)

    def reseed(self) -> None:
        """Restart the noise streams (a reset)."""
        self.sensor.reseed()
        if self.faulty_sensor is not None:
            self.faulty_sensor.reseed()

    def diagnostics(self) -> Dict[str, str]:
        """Return the key/values of /diagnostics: the faults active now, and the schedule."""
        plant = self.core.plant
        return {'active faults': active_summary(self.core.active_faults()),
                'fault schedule': active_summary(plant.schedule.faults if plant else ())}
