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

r"""
The machine with faults: the physics and the readings each fault changes (no rclpy).

Each fault changes the one machine's parameters, its equations or its readings, never a copy
of its stepping (docs/faults.md states each equation change):

- ``torque_loss`` (factor f): ``km' = f km`` and ``kb' = f kb`` (a weakened magnet lowers both);
- ``winding_resistance`` (factor f): ``R' = f R``, the winding ``Rm' = f R - Rc``;
- ``friction`` (damping b, N s/m): ``m v' = km i - m g_axis - b v``;
- ``driver_open``: the circuit opens, ``i = 0``: the current is set to 0 at the onset, the
  supply no longer reaches the motor (``U`` seen by the physics is 0) and no back-emf current
  can flow (``L i' = -R i``), so ``i`` stays exactly 0 and ``m v' = -m g_axis``;
- ``jam``: both end stops of the axis move to its position at the onset (its velocity is lost,
  as at a stop), so the end-stop machinery holds it there (the current keeps its held
  dynamics ``L i' = -R i + U``);
- ``payload_drop``: the payload leaves the fork: every moved mass loses ``payload_mass``;
- sensor kinds act on the reading only (:class:`FaultySensor`).
"""

from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .discrete import DiscreteModel
from .faults import ACTUATOR_KINDS, Fault, FaultSchedule, SENSOR_KINDS
from .model import TranselevatorModel
from .params import AXES, TranselevatorParams
from .sensor import PotSensor

PHYSICAL_KINDS = ACTUATOR_KINDS + ('payload_drop',)


class FaultedModel(TranselevatorModel):
    """
    The model with the equation changes that parameters alone cannot express.

    :param params: the (already faulted) parameters
    :param output_map: as :class:`TranselevatorModel`
    :param damping: per-axis extra viscous damping b (N s/m): ``v' = ... - (b/m) v``
    :param open_axes: axes whose circuit is open: no back-emf current (``L i' = -R i``)
    :param jams: axis -> position (m) where both its stops are
    """

    def __init__(self, params: TranselevatorParams, output_map: str = 'sensor',
                 damping: Sequence[float] = (0.0, 0.0, 0.0), open_axes: Sequence[int] = (),
                 jams: Optional[Dict[int, float]] = None):
        self.damping = tuple(float(b) for b in damping)
        self.open_axes = frozenset(open_axes)
        super().__init__(params, output_map)
        for axis, position in (jams or {}).items():
            self.lower_bounds[axis] = self.upper_bounds[axis] = float(position)

    def axis_block(self, axis: int) -> np.ndarray:
        """Return the 3x3 block of A for ``axis`` with its damping and open circuit."""
        block = super().axis_block(axis)
        block[1, 1] -= self.damping[axis] / self.params.moved_mass(axis)
        if axis in self.open_axes:
            block[2, 1] = 0.0
        return block

    def initial_state(self, position=(0.0, 0.0, 0.0)) -> np.ndarray:
        """State at rest at ``position``, checked against the travel (not a jam's stops)."""
        return TranselevatorModel(self.params, self.output_map).initial_state(position)


def faulted_params(params: TranselevatorParams, faults: Sequence[Fault]) -> TranselevatorParams:
    """Return ``params`` with the parameter changes of the physical ``faults``."""
    values: Dict[str, float] = {}
    for fault in faults:
        if fault.axis is None:
            if fault.kind == 'payload_drop':
                values['payload_mass'] = 0.0
            continue
        axis = params.axes[fault.axis]
        name = AXES[fault.axis]
        if fault.kind == 'torque_loss':
            values[f'{name}.torque_constant'] = axis.torque_constant * fault.magnitude
            values[f'{name}.back_emf_constant'] = axis.back_emf_constant * fault.magnitude
        elif fault.kind == 'winding_resistance':
            values[f'{name}.motor_resistance'] = (
                fault.magnitude * axis.resistance - axis.circuit_resistance)
    return params.with_flat(values) if values else params


def faulted_model(model: TranselevatorModel, faults: Sequence[Fault],
                  jams: Optional[Dict[int, float]] = None) -> TranselevatorModel:
    """Return the model of ``model``'s machine with the physical ``faults`` (itself if none)."""
    physical = [f for f in faults if f.kind in PHYSICAL_KINDS]
    if not physical:
        return model
    damping = [0.0, 0.0, 0.0]
    for fault in physical:
        if fault.kind == 'friction':
            damping[fault.axis] += fault.magnitude
    open_axes = [f.axis for f in physical if f.kind == 'driver_open']
    jams = {f.axis: (jams or {})[f.axis] for f in physical if f.kind == 'jam'}
    return FaultedModel(faulted_params(model.params, physical), model.output_map, damping,
                        open_axes, jams)


class FaultedPlant:
    """
    The one machine (:class:`DiscreteModel`) under a fault schedule, segment by segment.

    Between fault boundaries the physics is a :class:`DiscreteModel` of the faulted model;
    at a boundary the state changes as the onset requires (a jam loses its velocity, an open
    circuit its current).  :meth:`simulate` runs a per-step input table through the
    segments; :class:`~transelevator_ros.core.simulation.Simulation` calls :meth:`enter`,
    :meth:`discrete` and :meth:`effective_input` around its own segments, so both front
    ends step the same maps.

    :param model: the healthy model (the parameters as told)
    :param schedule: the faults and their steps
    :param dt: the physics step (s); :param chunk: see :class:`DiscreteModel`
    """

    def __init__(self, model: TranselevatorModel, schedule: FaultSchedule, dt: float,
                 chunk: int = 256):
        self.schedule = schedule
        self.dt = float(dt)
        self.chunk = int(chunk)
        self.model = model
        self._active: Tuple[int, ...] = ()
        self._jams: Dict[int, float] = {}
        self._cache: Dict[tuple, DiscreteModel] = {}
        self._current = DiscreteModel(model, self.dt, self.chunk)
        self._healthy = self._current

    def set_model(self, model: TranselevatorModel) -> None:
        """Use new told parameters (a payload announced, ...); the faults stay."""
        self.model = model
        self._cache.clear()
        self._healthy = DiscreteModel(model, self.dt, self.chunk)
        self._current = self._build()

    def active_faults(self) -> List[Fault]:
        """Return the faults active now (after the last :meth:`enter`)."""
        return [self.schedule.faults[k] for k in self._active]

    def physical_active(self) -> List[Fault]:
        """Return the active faults that change the physics."""
        return [f for f in self.active_faults() if f.kind in PHYSICAL_KINDS]

    def _key(self) -> tuple:
        return tuple(sorted((f.kind, f.axis, f.magnitude) for f in self.physical_active())) + \
            tuple(sorted(self._jams.items()))

    def _build(self) -> DiscreteModel:
        if not self.physical_active():
            return self._healthy
        key = self._key()
        if key not in self._cache:
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = DiscreteModel(
                faulted_model(self.model, self.physical_active(), self._jams), self.dt,
                self.chunk)
        return self._cache[key]

    def enter(self, step: int, x: np.ndarray) -> np.ndarray:
        """Make the faults active at ``step`` the current ones; return the state after onset."""
        active = self.schedule.active(step)
        if active == self._active:
            return x
        x = np.array(x, dtype=float)
        started = [self.schedule.faults[k] for k in active if k not in self._active]
        self._active = active
        self._jams = {k: q for k, q in self._jams.items()
                      if any(f.kind == 'jam' and f.axis == k for f in self.physical_active())}
        for fault in started:
            if fault.kind == 'jam':
                self._jams[fault.axis] = float(x[3 * fault.axis])
                x[3 * fault.axis + 1] = 0.0
            elif fault.kind == 'driver_open':
                x[3 * fault.axis + 2] = 0.0
        self._current = self._build()
        return x

    def restart(self, step: int, x: np.ndarray) -> np.ndarray:
        """Forget the onsets seen (a reset to rest): the faults active at ``step`` start anew."""
        self._active, self._jams, self._current = (), {}, self._healthy
        return self.enter(step, x)

    def discrete(self) -> DiscreteModel:
        """Return the step maps of the machine as it is now."""
        return self._current

    def effective_input(self, u: np.ndarray) -> np.ndarray:
        """Return the voltages reaching the motors: 0 on an axis whose circuit is open."""
        opened = [f.axis for f in self.physical_active() if f.kind == 'driver_open']
        if not opened:
            return u
        u = np.array(u, dtype=float)
        u[opened] = 0.0
        return u

    def next_boundary(self, step: int) -> Optional[int]:
        """Return the first fault boundary after ``step`` (None if none)."""
        return self.schedule.next_boundary(step)

    def simulate(self, x0, inputs) -> np.ndarray:
        """
        Return the trajectory (N+1, 9) from ``x0`` at step 0 under per-step ``inputs`` (N, 3).

        Row k is the state at step k; an onset at step k changes row k (the state the next
        step starts from).
        """
        inputs = np.asarray(inputs, dtype=float)
        out = np.empty((inputs.shape[0] + 1, 9))
        x = self.restart(0, np.asarray(x0, dtype=float))
        out[0] = x
        step = 0
        total = inputs.shape[0]
        while step < total:
            boundary = self.next_boundary(step)
            end = total if boundary is None else min(boundary, total)
            u = inputs[step:end]
            opened = [f.axis for f in self.physical_active() if f.kind == 'driver_open']
            if opened:
                u = u.copy()
                u[:, opened] = 0.0
            out[step + 1:end + 1] = self._current.simulate(x, u)[1:]
            step = end
            x = self.enter(step, out[step])
            out[step] = x
        return out


class FaultySensor:
    """
    The potentiometers with the sensor faults of a schedule, on top of :class:`PotSensor`.

    Per axis, in this order: ``pot_gain`` and ``pot_offset`` change the divider's reading
    ``Vo' = gain Vo + offset`` and ``pot_noise`` adds its own Gaussian noise (seeded by the
    seed and the fault's index, one draw per sample while active) before the sensor's noise
    and ADC; ``pot_stuck`` then holds the first reading of its interval (noise included: the
    acquisition froze) and ``pot_open`` reads exactly 0 V.

    :param sensor: the healthy sensor (its noise stream is kept: one draw per sample)
    :param schedule: the faults and their steps
    :param model: the model whose output map gives the reading per metre
    """

    def __init__(self, sensor: PotSensor, schedule: FaultSchedule, model: TranselevatorModel):
        self.sensor = sensor
        self.schedule = schedule
        self._scale = np.array([model.C[k, 3 * k] for k in range(3)])
        self._rngs = {k: np.random.default_rng([sensor.seed, k])
                      for k, f in enumerate(schedule.faults) if f.kind == 'pot_noise'}
        self._frozen: Dict[int, float] = {}

    def set_model(self, model: TranselevatorModel) -> None:
        """Use the output map of ``model`` (the sensor's own is set by its owner)."""
        self._scale = np.array([model.C[k, 3 * k] for k in range(3)])

    def reseed(self) -> None:
        """Restart the extra noise streams and forget frozen readings (a reset)."""
        self._rngs = {k: np.random.default_rng([self.sensor.seed, k]) for k in self._rngs}
        self._frozen = {}

    def read(self, states: np.ndarray, steps: Sequence[int]) -> np.ndarray:
        """Return the readings (n, 3) of the samples ``states`` taken at physics ``steps``."""
        states = np.asarray(states, dtype=float)
        steps = np.asarray(steps, dtype=np.int64)
        sensor_faults = [(k, f) for k, f in enumerate(self.schedule.faults)
                         if f.kind in SENSOR_KINDS]
        if not sensor_faults or not len(steps):
            return self.sensor.read(states)
        masks = {}
        for k, fault in sensor_faults:
            on, off = self.schedule.onsets[k], self.schedule.ends[k]
            masks[k] = (steps >= on) & (steps < (off if off is not None else np.iinfo(
                np.int64).max))
        shifted = states.copy()
        volts = self.sensor.ideal(states)
        changed = volts.copy()
        for k, fault in sensor_faults:
            mask, a = masks[k], fault.axis
            if fault.kind == 'pot_gain':
                changed[mask, a] *= fault.magnitude
        for k, fault in sensor_faults:
            mask, a = masks[k], fault.axis
            if fault.kind == 'pot_offset':
                changed[mask, a] += fault.magnitude
            elif fault.kind == 'pot_noise' and mask.any():
                changed[mask, a] += self._rngs[k].normal(0.0, fault.magnitude, int(mask.sum()))
        shifted[:, 0::3] = changed / self._scale
        out = self.sensor.read(shifted)
        for k, fault in sensor_faults:
            mask, a = masks[k], fault.axis
            if fault.kind == 'pot_stuck' and mask.any():
                first = int(np.flatnonzero(mask)[0])
                if k not in self._frozen:
                    self._frozen[k] = float(out[first, a])
                out[mask, a] = self._frozen[k]
        for k, fault in sensor_faults:
            if fault.kind == 'pot_open':
                out[masks[k], fault.axis] = 0.0
        return out


def active_summary(faults: Sequence[Fault]) -> str:
    """Return the active faults in one line ('none' if none)."""
    return '; '.join(f.describe() for f in faults) if faults else 'none'
