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
Per-axis designs on the exact ZOH model: the Kalman filter and the LQR servo gains.

Pure numpy/scipy.  Each axis ``k`` of eqs. 40-48 (one 3x3 block of eq. 53's A, its input
column of B and gravity column of F) is discretised once per sample period with
``expm`` of the augmented matrix ``[[A_k, B_k, F_k], [0, 0, 0]]``
(:meth:`TranselevatorModel.augmented_axis_matrix`), the same exact step
:class:`~transelevator_ros.core.discrete.DiscreteModel` runs.  Both designs are redone when
the parameters change (the payload moves the slow pole of the lift from about -30 to about
-1.5 1/s between 0 and 10 kg), so they hold over the payload range by gain scheduling on
the mass the controller is told.

Kalman filter (:func:`kalman_gain`): state ``[q, v, i, d]`` with ``d`` an input-voltage
disturbance (V, a random walk) that absorbs a constant force the model does not know, such
as a payload not yet told, so that the position estimate stays unbiased.  Measurement
``y = (Vomax/qmax) q + n`` (eqs. 24-26, 30), ``var(n) = sigma^2 + Delta^2/12 + sigma_0^2``
(sensor noise, ADC step ``Delta = Vomax/(2^bits - 1)``, a floor ``sigma_0`` that keeps the
Riccati equation regular with an ideal sensor).  Process noise (a stated choice, see
:class:`ObserverTuning`): an unknown white voltage error on the input, ``sigma_u^2 B_d B_d^T``,
and the disturbance's random walk ``(sigma_F R / km)^2 T``: a force on the link (N/sqrt(s))
expressed in volts, so one force intensity suits the three axes although a volt moves the
lift ~20 times harder than the travel.  Steady-state gain from
``scipy.linalg.solve_discrete_are``.

Servo (:func:`servo_gain`): discrete LQR on ``[q - q_r, v - v_r, i - i_r, xi]`` with the
integral ``xi[k+1] = xi[k] + T (q[k] - q_r[k])`` (integral action), Bryson weights
(:class:`ServoTuning`: the error of each state that costs as much as the voltage limit).
"""

import math
from typing import NamedTuple, Tuple

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from .model import FREE, TranselevatorModel


class ObserverTuning(NamedTuple):
    """
    Process and measurement noise of the Kalman filter (documented choices).

    :param input_noise: std (V) of an unknown voltage error per sample
    :param disturbance_force: random-walk intensity of an unknown force on each link x z y
        (N/sqrt(s)); the filter's input disturbance is that force in volts, ``F R / km``.
        The lift's is 10 times larger: it carries the payload's weight, the one large force
        that can be wrong (a payload not yet told)
    :param noise_floor: std (V) added to every measurement noise (an ideal sensor too)
    """

    input_noise: float = 0.01
    disturbance_force: Tuple[float, float, float] = (0.003, 0.03, 0.003)
    noise_floor: float = 1e-4


class ServoTuning(NamedTuple):
    """
    Bryson weights of the LQR per axis (x, z, y): errors that cost as much as ``voltage``.

    The lift's are ~20 times looser than the others: a volt moves it ~20 times harder
    (0.49 m/s per V at 0 kg), and with the travel's weights its loop would cross over near
    300 rad/s, where the 1-3 ms a paced simulator takes to apply a command already costs
    the phase margin.  With these the loops stay stable for any input delay up to 3 ms, at
    sample periods of 1, 2 and 4 ms and payloads 0, 5 and 10 kg (docs/controller.md).

    :param position: m, per axis
    :param velocity: m/s, per axis
    :param integral: m s, per axis
    :param voltage: V (the share of the limit feedback may use)
    """

    position: Tuple[float, float, float] = (1e-3, 2e-2, 1e-3)
    velocity: Tuple[float, float, float] = (0.03, 1.0, 2.0)
    integral: Tuple[float, float, float] = (5e-5, 5e-4, 5e-5)
    voltage: float = 24.0


def axis_discrete(model: TranselevatorModel, axis: int,
                  period: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH step of one free axis over ``period``: (Ad 3x3, Bd (3,), Fd (3,))."""
    step = expm(model.augmented_axis_matrix(axis, FREE) * period)
    return step[:3, :3], step[:3, 3], step[:3, 4]


def measurement_variance(model: TranselevatorModel, axis: int, noise_std: float,
                         adc_bits: int, floor: float) -> float:
    """Variance (V^2) of a potentiometer sample: noise, ADC step^2/12 and the floor."""
    ax = model.params.axes[axis]
    step = ax.pot_max_voltage / (2 ** int(adc_bits) - 1) if adc_bits > 0 else 0.0
    return noise_std ** 2 + step ** 2 / 12.0 + floor ** 2


def kalman_model(model: TranselevatorModel, axis: int, period: float,
                 tuning: ObserverTuning = ObserverTuning()
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Filter model of one axis on ``[q, v, i, d]``: (A 4x4, H 1x4, process noise Q 4x4)."""
    ax = model.params.axes[axis]
    ad, bd, _ = axis_discrete(model, axis, period)
    a = np.eye(4)
    a[:3, :3] = ad
    a[:3, 3] = bd
    b = np.r_[bd, 0.0]
    h = np.array([[ax.pot_max_voltage / ax.travel, 0.0, 0.0, 0.0]])
    q = tuning.input_noise ** 2 * np.outer(b, b)
    volts_per_newton = ax.resistance / ax.torque_constant
    q[3, 3] = (tuning.disturbance_force[axis] * volts_per_newton) ** 2 * period
    return a, h, q


def kalman_gain(model: TranselevatorModel, axis: int, period: float, variance: float,
                tuning: ObserverTuning = ObserverTuning()) -> np.ndarray:
    """
    Steady-state Kalman gain (4,) of axis ``axis`` for ``[q, v, i, d]``.

    The gain corrects the predicted state with the innovation ``y - c q`` (V).
    """
    a, h, q = kalman_model(model, axis, period, tuning)
    prior = solve_discrete_are(a.T, h.T, q, np.array([[variance]]))
    return (prior @ h.T / (h @ prior @ h.T + variance)).reshape(4)


def servo_gain(model: TranselevatorModel, axis: int, period: float,
               tuning: ServoTuning = ServoTuning()) -> Tuple[np.ndarray, np.ndarray]:
    """
    LQR gain (4,) on ``[q, v, i, xi]`` errors and the closed-loop eigenvalues (1/s).

    ``u = u_ff - K @ [q - q_r, v - v_r, i - i_r, xi]``.
    """
    ad, bd, _ = axis_discrete(model, axis, period)
    a = np.zeros((4, 4))
    a[:3, :3] = ad
    a[3, 0] = period
    a[3, 3] = 1.0
    b = np.r_[bd, 0.0].reshape(4, 1)
    ax = model.params.axes[axis]
    current = tuning.voltage / ax.resistance
    q = np.diag([tuning.position[axis] ** -2, tuning.velocity[axis] ** -2, current ** -2,
                 tuning.integral[axis] ** -2])
    r = np.array([[tuning.voltage ** -2]])
    cost = solve_discrete_are(a, b, q, r)
    gain = np.linalg.solve(r + b.T @ cost @ b, b.T @ cost @ a).reshape(4)
    closed = np.linalg.eigvals(a - b @ gain.reshape(1, 4)).astype(complex)
    return gain, np.log(closed) / period


def _delayed_loop(model: TranselevatorModel, axis: int, period: float, gain: np.ndarray,
                  delay: float) -> np.ndarray:
    """
    Closed-loop matrix of the servo law with its input applied ``delay`` s after the sample.

    With ``delay = (d + f) T`` (``d`` whole periods, ``0 <= f < 1``) the input held over
    sample ``k`` is ``u[k-d-1]`` for the first ``f T`` and ``u[k-d]`` for the rest (the
    modified z-transform of a ZOH with a delay): ``x+ = Ad x + B1 u[k-d-1] + B0 u[k-d]``,
    ``B0 = G((1 - f) T)``, ``B1 = Phi((1 - f) T) G(f T)``, ``G(t) = int_0^t e^(A s) ds B``.
    The state is ``[q, v, i, xi, u[k-1] ... u[k-d-1]]``.
    """
    whole = int(math.floor(delay / period + 1e-12))
    fraction = delay / period - whole
    augmented = model.augmented_axis_matrix(axis, FREE)[:4, :4]
    late = expm(augmented * (1.0 - fraction) * period)
    early = expm(augmented * fraction * period)
    b0 = late[:3, 3]
    b1 = late[:3, :3] @ early[:3, 3]
    ad = expm(augmented * period)[:3, :3]
    size = 4 + whole + 1
    loop = np.zeros((size, size))
    loop[:3, :3] = ad
    loop[3, 0], loop[3, 3] = period, 1.0
    law = -np.asarray(gain, dtype=float)          # u[k] = law @ [q, v, i, xi]
    if whole == 0:
        loop[:3, :4] += np.outer(b0, law)           # u[k] acts within the sample
    else:
        loop[:3, 4 + whole - 1] += b0               # u[k-d]
    loop[:3, 4 + whole] += b1                       # u[k-d-1]
    loop[4, :4] = law                               # the input history shifts by one
    for j in range(1, whole + 1):
        loop[4 + j, 4 + j - 1] = 1.0
    return loop


def delay_margin(model: TranselevatorModel, axis: int, period: float, gain: np.ndarray,
                 longest: float = 0.05) -> float:
    """
    Return the shortest input delay (s) that makes the servo loop of ``axis`` unstable.

    The loop is the LQR law on the exact state (the observer reads the applied inputs with
    their stamps, so its estimate is not delayed; by the separation principle the margin is
    the state-feedback one) and the exact ZOH axis with the delayed input of
    :func:`_delayed_loop`.  Scanned in steps of one period, then bisected to 10 us;
    ``longest`` when still stable there.
    """
    def stable(delay):
        return float(np.max(np.abs(np.linalg.eigvals(
            _delayed_loop(model, axis, period, gain, delay))))) < 1.0

    step = period
    low = 0.0
    while low + step <= longest:
        if not stable(low + step):
            high = low + step
            while high - low > 1e-5:
                middle = 0.5 * (low + high)
                low, high = (middle, high) if stable(middle) else (low, middle)
            return low
        low += step
    return longest
