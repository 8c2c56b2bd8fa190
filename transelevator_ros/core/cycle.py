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
The single-command cycle of an automated warehouse: legs, their minimum-time bounds, a run.

A retrieval from a shelf at ``(x, z)`` to the home station, starting and ending at home (all
three axes resting on their lower stops):

1. to the shelf: x and z move together (the fork rests on its stop);
2. fork out under the load (y to ``reach``);
3. lift ``lift`` m: the load is now on the fork (``payload_mass`` set before this leg);
4. fork in, loaded (y to its stop);
5. back home: x to its stop, z to ``lift`` above the home level;
6. fork out at the home station;
7. lower onto the station (z to its stop; the payload is released after this leg);
8. fork in, empty (y to its stop): home again.

The bound of a leg is the largest, over the axes it moves, of the minimum rest-to-rest time
under the voltage limit (:func:`transelevator_ros.core.min_time.minimum_time`, with the
payload of that leg).  Pure numpy; :func:`run_cycle` drives a
:class:`~transelevator_ros.core.closed_loop.ClosedLoop`, the storage_cycle node the ROS graph.
"""

from typing import List, NamedTuple, Optional, Tuple

import numpy as np

from .controller import Point
from .min_time import minimum_time
from .params import TranselevatorParams


CONTACT_GAP = 1e-6
"""m: closer than this to a stop counts as on it."""


class CycleSpec(NamedTuple):
    """Where the shelf is and what the load weighs (m, kg)."""

    shelf_x: float = 0.30
    shelf_z: float = 0.20
    reach: float = 0.20
    lift: float = 0.03
    payload: float = 5.0


class Leg(NamedTuple):
    """
    One leg: targets per axis index (m; None = stays), payload during it (kg).

    ``release`` is set for the leg after which the payload leaves the fork.
    """

    name: str
    targets: Tuple[Optional[float], Optional[float], Optional[float]]
    payload: float
    release: bool = False


class LegResult(NamedTuple):
    """
    A leg as run: time (s), its bound (s), final error per axis (m), peak contact speed (m/s).

    The final error is that of every axis, moved in the leg or standing.
    """

    name: str
    time: float
    bound: float
    final_error: Tuple[float, float, float]
    contact_speed: float

    @property
    def ratio(self) -> float:
        """Leg time over its bound."""
        return self.time / self.bound if self.bound > 0.0 else float('nan')


def storage_legs(spec: CycleSpec = CycleSpec()) -> List[Leg]:
    """Return the eight legs of the cycle (module docstring), in order."""
    x, z, reach, lift, load = spec.shelf_x, spec.shelf_z, spec.reach, spec.lift, spec.payload
    return [
        Leg('to shelf', (x, z, None), 0.0),
        Leg('fork out', (None, None, reach), 0.0),
        Leg('lift', (None, z + lift, None), load),
        Leg('fork in', (None, None, 0.0), load),
        Leg('to home', (0.0, lift, None), load),
        Leg('fork out', (None, None, reach), load),
        Leg('lower', (None, 0.0, None), load, release=True),
        Leg('fork in', (None, None, 0.0), 0.0),
    ]


def leg_bound(params: TranselevatorParams, start, leg: Leg,
              voltage_limit=(24.0, 24.0, 24.0)) -> float:
    """Minimum time (s) of ``leg`` from positions ``start`` (x z y): the slowest axis's bound."""
    loaded = TranselevatorParams(**{**params.__dict__, 'payload_mass': leg.payload})
    bound = 0.0
    for k, target in enumerate(leg.targets):
        if target is not None and abs(target - start[k]) > 0.0:
            bound = max(bound, minimum_time(loaded, k, float(start[k]), float(target),
                                            float(voltage_limit[k])).time)
    return bound


def leg_positions(legs: List[Leg], home=(0.0, 0.0, 0.0)) -> List[Tuple[float, float, float]]:
    """Positions (x z y) at the start of each leg, from ``home``."""
    here = list(home)
    starts = []
    for leg in legs:
        starts.append(tuple(here))
        here = [q if t is None else t for q, t in zip(here, leg.targets)]
    return starts


def contact_speed(states: np.ndarray, upper) -> float:
    """
    Return the largest |v| (m/s) just before an axis reaches a stop, in true states (n, 9).

    An axis within 1 um of a stop is on it (the simulator's event step may leave it a
    rounding error away, at rest).
    """
    q, v = states[:, 0::3], states[:, 1::3]
    on_stop = (q <= CONTACT_GAP) | (q >= np.asarray(upper) - CONTACT_GAP)
    arrives = on_stop[1:] & ~on_stop[:-1]
    speeds = np.abs(v[:-1][arrives])
    return float(speeds.max()) if speeds.size else 0.0


def stops_met(states: np.ndarray, upper) -> List[Tuple[int, int, int]]:
    """
    Return every arrival on a stop in true states (n, 9): (axis, -1 lower / +1 upper, row).

    An arrival is a row on a stop (within 1 um) after one off it; a run that starts on a
    stop and leaves it has not met it.  A controller meets only the stops it was sent to.
    """
    q = states[:, 0::3]
    top = np.asarray(upper, dtype=float)
    lower, higher = q <= CONTACT_GAP, q >= top - CONTACT_GAP
    on_stop = lower | higher
    arrives = on_stop[1:] & ~on_stop[:-1]
    rows, axes = np.nonzero(arrives)
    return [(int(k), -1 if lower[r + 1, k] else 1, int(r + 1)) for r, k in zip(rows, axes)]


def run_cycle(loop, spec: CycleSpec = CycleSpec(), dwell: float = 0.5,
              timeout: float = 60.0) -> List[LegResult]:
    """
    Run the cycle on a :class:`~transelevator_ros.core.closed_loop.ClosedLoop`.

    After each leg the loop dwells ``dwell`` s: the final error is the true position averaged
    over it, minus the target.  The payload is set on plant and controller together.

    :raises RuntimeError: a leg does not arrive within ``timeout`` s
    """
    legs = storage_legs(spec)
    results = []
    upper = loop.plant_model.upper_bounds
    for leg, start in zip(legs, leg_positions(legs)):
        if loop.params.payload_mass != leg.payload:
            loop.set_payload(plant=leg.payload, told=leg.payload)
        names = [loop.controller.joint_names[k] for k, t in enumerate(leg.targets)
                 if t is not None]
        begin = loop.time
        loop.submit(names, [Point(0.0, [float(t) for t in leg.targets if t is not None])])
        arrival = loop.run_until_arrived(timeout)
        if arrival is None:
            why = loop.controller.message if loop.controller.abort else f'in {timeout} s'
            raise RuntimeError(f'leg {leg.name!r} did not arrive {why}')
        settle_end = loop.time
        loop.run_for(dwell)
        held = loop.record(settle_end)
        after = loop.record(begin)
        end = [q if t is None else t for q, t in zip(start, leg.targets)]
        error = tuple(float(np.mean(held.state[:, 3 * k]) - end[k]) for k in range(3))
        results.append(LegResult(leg.name, arrival - begin,
                                 leg_bound(loop.params, start, leg,
                                           loop.controller.settings.voltage_limit),
                                 error, contact_speed(after.state, upper)))
        if leg.release:
            loop.set_payload(plant=0.0, told=0.0)
    return results
