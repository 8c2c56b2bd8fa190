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
The crane, its sensor, the observer and the controller in one loop, without ROS.

The machine is sim_node's own core: :class:`~transelevator_ros.core.simulation.Simulation`
(exact ZOH with end stops, command clamping, the applied-input record) and
:class:`~transelevator_ros.core.sensor.PotSensor` (eqs. 24-26 and 30, noise, ADC).  Every
``physics_rate / publish_rate`` steps the sensor is read; the observer takes the sample and
the applied-input record, the controller answers with voltages, applied from that sample
on (sim_node's lockstep contract) or ``delay_steps`` physics steps later (a paced simulator
receiving the command late; any number of steps, and changeable mid-run), a command may be
dropped (``drop_probability``), and :meth:`ClosedLoop.stall` runs the plant on its last
command while the controller hears nothing (a stopped process; the simulator's watchdog
``command_timeout`` and ``lift_brake`` act as in sim_node).  The applied-input record goes
to the observer and to the controller (its delay watch).  Used by the tests and the
benchmark.
"""

from typing import List, NamedTuple, Optional, Sequence

import numpy as np

from .control_design import ObserverTuning
from .controller import CraneController, Point
from .model import TranselevatorModel
from .observer import CraneObserver
from .params import TranselevatorParams
from .sensor import PotSensor
from .servo import ServoSettings
from .simulation import Simulation


class LoopConfig(NamedTuple):
    """Rates and sensor of the loop (the sim_node parameters of the same names)."""

    physics_rate: float = 1000.0
    publish_rate: float = 1000.0
    sensor_noise_std: float = 0.0
    adc_bits: int = 0
    seed: int = 0
    delay_steps: int = 0
    drop_probability: float = 0.0
    command_timeout: float = 0.0
    lift_brake: bool = False


class Record(NamedTuple):
    """Arrays of a run, one row per sample: time s, true state (n, 9), estimate, input."""

    time: np.ndarray
    state: np.ndarray
    estimate: np.ndarray
    voltage: np.ndarray


class ClosedLoop:
    """
    Plant + sensor + :class:`CraneObserver` + :class:`CraneController`.

    :param params: the plant's parameters (payload included)
    :param config: rates and sensor
    :param settings: controller settings (its period is set from the publish rate)
    :param tuning: observer tuning
    :param initial_position: m, x z y, at rest
    """

    def __init__(self, params: TranselevatorParams = TranselevatorParams(),
                 config: LoopConfig = LoopConfig(), settings: Optional[ServoSettings] = None,
                 tuning: ObserverTuning = ObserverTuning(), initial_position=(0.0, 0.0, 0.0)):
        self.config = config
        self.steps_per_sample = int(round(config.physics_rate / config.publish_rate))
        self.physics_dt = 1.0 / config.physics_rate
        period = self.steps_per_sample * self.physics_dt
        settings = (settings or ServoSettings())._replace(period=period)
        self.params = params
        self.plant_model = TranselevatorModel(params)
        self.sim = Simulation(self.plant_model, config.physics_rate, initial_position,
                              voltage_limit=settings.voltage_limit,
                              chunk=max(self.steps_per_sample, 8),
                              command_timeout=config.command_timeout)
        if config.lift_brake:
            self.sim.set_lift_brake(True)
        self.delay_steps = int(config.delay_steps)
        self.drop_probability = float(config.drop_probability)
        self.dropped = 0
        self._drops = np.random.default_rng(config.seed + 1)
        self.sensor = PotSensor(self.plant_model, config.sensor_noise_std, config.adc_bits,
                                config.seed)
        told = TranselevatorModel(params)
        self.observer = CraneObserver(told, period, self.physics_dt, config.sensor_noise_std,
                                      config.adc_bits, tuning)
        self.controller = CraneController(told, settings)
        self._rows: List[tuple] = []

    @property
    def x(self) -> np.ndarray:
        """Return the true state (9,)."""
        return self.sim.x

    @property
    def step(self) -> int:
        """Return the physics steps since the start."""
        return self.sim.step

    @property
    def time(self) -> float:
        """Return how many seconds have been simulated."""
        return self.step * self.physics_dt

    def set_payload(self, plant: Optional[float] = None, told: Optional[float] = None) -> None:
        """Change the payload (kg) of the plant and/or the one the observer and controller use."""
        if plant is not None:
            self.params = TranselevatorParams(**{**self.params.__dict__,
                                                 'payload_mass': float(plant)})
            self.plant_model = TranselevatorModel(self.params)
            self.sim.set_model(self.plant_model)
        if told is not None:
            model = TranselevatorModel(TranselevatorParams(
                **{**self.observer.model.params.__dict__, 'payload_mass': float(told)}))
            self.observer.set_model(model, self._stamp(self.sim.step))
            self.controller.set_model(model)

    def _stamp(self, step: int) -> int:
        return int(round(step * self.physics_dt * 1e9))

    def sample(self) -> None:
        """One sample: measure, estimate, control, then run the plant to the next sample."""
        step = self.sim.step
        state = self.sim.x.copy()
        reading = self.sensor.read(state[None])[0]
        estimate = self.observer.update(self._stamp(step), reading)
        u = self.controller.step(estimate)
        if self.drop_probability and self._drops.random() < self.drop_probability:
            self.dropped += 1
        else:
            self.sim.command(list(u), step + self.delay_steps)
        self.sim.advance_to(step + self.steps_per_sample)
        self._take_applied()
        estimated = np.concatenate((estimate.position, estimate.velocity))
        self._rows.append((step * self.physics_dt, state, estimated, self.sim.u.copy()))

    def _take_applied(self) -> None:
        for applied_step, voltages in self.sim.drain_applied():
            self.observer.add_input(self._stamp(applied_step), voltages)
            self.controller.applied(self._stamp(applied_step), voltages)

    def stall(self, duration: float) -> None:
        """
        Let the controller hear nothing for ``duration`` s (its process stopped).

        The plant runs on the commands it has (the watchdog may cut them); the samples of
        the stall are not seen (a KEEP_LAST depth-1 reader holds only the newest), and the
        applied records of the stall reach the observer when the loop resumes.
        """
        samples = max(1, int(round(duration * self.config.publish_rate)))
        end = self.sim.step + samples * self.steps_per_sample
        while self.sim.step < end:
            state = self.sim.x.copy()
            self._rows.append((self.sim.step * self.physics_dt, state,
                               self._rows[-1][2] if self._rows else np.zeros(6),
                               self.sim.u.copy()))
            self.sim.advance_to(min(self.sim.step + self.steps_per_sample, end))
        self._take_applied()

    def submit(self, names: Sequence[str], points: Sequence[Point]) -> float:
        """Give the controller a goal now (see :meth:`CraneController.submit`)."""
        if not self.controller.started:
            self.sample()
        return self.controller.submit(self.time, names, points)

    def go(self, positions, names=None) -> float:
        """Single-point goal to ``positions`` (x z y or the named joints)."""
        names = list(names or self.controller.joint_names)
        return self.submit(names, [Point(0.0, [float(q) for q in positions])])

    def run_for(self, duration: float) -> None:
        """Run ``duration`` s of simulated time."""
        end = self.time + duration
        while self.time < end - 1e-12:
            self.sample()

    def run_until_arrived(self, timeout: float) -> Optional[float]:
        """Run until the goal is reached (its arrival time) or aborted or timed out (None)."""
        end = self.time + timeout
        while (self.controller.arrival is None and self.controller.state != 'aborted'
               and self.time < end):
            self.sample()
        return self.controller.arrival

    def record(self, since: float = 0.0) -> Record:
        """Arrays of the samples at or after ``since`` (s)."""
        rows = [r for r in self._rows if r[0] >= since - 1e-12]
        return Record(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                      np.array([r[2] for r in rows]), np.array([r[3] for r in rows]))
