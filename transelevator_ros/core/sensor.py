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
The potentiometers as the machine's only sensors: Vo = C X, Gaussian noise, ADC quantisation.

The noise-free reading is the model's output map (eqs. 24-26 and 30: Vo = Vomax q / qmax by
default).  Two fake-hardware effects follow, in this order, both off by default:

- Gaussian noise of standard deviation ``noise_std`` (V) on each channel.  Draws come from one
  generator seeded with ``seed``, one draw of three values per output sample, in sample
  order: the k-th sample read after construction or :meth:`PotSensor.reseed` gets the k-th
  draw.  So two front ends that read the same samples (sim_node publishing at its publish
  rate, ``transelevator simulate --output-rate`` at the same rate) see the same noise.
- An ADC of ``adc_bits`` bits over 0..Vomax: the reading is clipped to that range and rounded to
  one of 2^bits levels (2^bits - 1 steps of Vomax / (2^bits - 1)).
"""

import numpy as np

from .model import TranselevatorModel

MAX_ADC_BITS = 32


class SensorError(ValueError):
    """An impossible sensor setting (names it and the value)."""


class PotSensor:
    """
    Potentiometer readings of a model's states, with optional noise and quantisation.

    :param model: the model whose output map (C) and Vomax are used
    :param noise_std: standard deviation of the Gaussian noise (V), 0 = ideal
    :param adc_bits: ADC resolution over 0..Vomax, 0 = no quantisation
    :param seed: seed of the noise generator (an integer >= 0)
    """

    def __init__(self, model: TranselevatorModel, noise_std: float = 0.0, adc_bits: int = 0,
                 seed: int = 0):
        self.set_model(model)
        self.set_noise_std(noise_std)
        self.set_adc_bits(adc_bits)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise SensorError(f'seed must be an integer >= 0, got {seed!r}')
        self.seed = int(seed)
        self.reseed()

    def set_model(self, model: TranselevatorModel) -> None:
        """Use the output map and Vomax of ``model`` from now on."""
        self._gain = np.array([model.C[k, 3 * k] for k in range(3)])
        self._vomax = np.array([axis.pot_max_voltage for axis in model.params.axes])

    def set_noise_std(self, noise_std: float) -> None:
        """Set the noise standard deviation (V, finite, >= 0)."""
        value = float(noise_std)
        if not np.isfinite(value) or value < 0.0:
            raise SensorError(f'sensor noise std must be finite and >= 0 V, got {noise_std!r}')
        self.noise_std = value

    def set_adc_bits(self, adc_bits: int) -> None:
        """Set the ADC resolution (0 = off, at most :data:`MAX_ADC_BITS`)."""
        if isinstance(adc_bits, bool) or int(adc_bits) != adc_bits or not (
                0 <= adc_bits <= MAX_ADC_BITS):
            raise SensorError(f'adc_bits must be an integer in [0, {MAX_ADC_BITS}], '
                              f'got {adc_bits!r}')
        self.adc_bits = int(adc_bits)

    def reseed(self) -> None:
        """Restart the noise sequence from the seed (the next sample gets the first draw)."""
        self._rng = np.random.default_rng(self.seed)

    def ideal(self, states) -> np.ndarray:
        """Noise-free readings Vo = C X of states (n, 9): array (n, 3), V."""
        return np.asarray(states, dtype=float)[:, 0::3] * self._gain

    def read(self, states) -> np.ndarray:
        """
        Return the readings of the samples ``states`` (n, 9), in order: array (n, 3), V.

        Draws the noise of the next n samples (none when the noise is off).
        """
        volts = self.ideal(states)
        if self.noise_std > 0.0:
            volts = volts + self._rng.normal(0.0, self.noise_std, volts.shape)
        if self.adc_bits > 0:
            levels = float(2 ** self.adc_bits - 1)
            volts = np.round(np.clip(volts / self._vomax, 0.0, 1.0) * levels) / levels \
                * self._vomax
        return volts

    @property
    def adc_step(self) -> np.ndarray:
        """Quantisation step of each channel (V), 0 without ADC."""
        if self.adc_bits == 0:
            return np.zeros(3)
        return self._vomax / float(2 ** self.adc_bits - 1)
