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
A Gaussian reading clipped to the ADC's range: its mean, variance and Fisher information.

sim_node's sensor adds Gaussian noise to Vo and clips it to 0..Vomax before quantising
(the ADC range).  At an end stop the noise-free Vo sits on a rail, so half the readings are
clipped and their mean is off the rail by about 0.4 sigma: a fit that compares readings with
the noise-free Vo there is biased.  The identification compares them with the mean of the
clipped reading instead, ``E[clip(Vo + n, lo, hi)]``, n ~ N(0, sigma^2) (exact formulas of
the censored normal; with :math:`\alpha = (lo - \mu)/\sigma`, :math:`\beta = (hi - \mu)/\sigma`):

.. math::

    E = \mu + \sigma\,[\alpha\Phi(\alpha) + \beta(1 - \Phi(\beta)) + \phi(\alpha) - \phi(\beta)]

A rail of ``-inf``/``inf`` is no rail.  Quantisation (steps far below sigma) is not modelled.
"""

import numpy as np
from scipy.special import log_ndtr, ndtr

_LIMIT = 40.0
"""Standardised distances beyond this are infinite (Phi is 0 or 1 to double precision)."""

_LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)


def _standard(mu, sigma, lo, hi):
    mu = np.asarray(mu, dtype=float)
    alpha = np.clip((lo - mu) / sigma, -_LIMIT, _LIMIT)
    beta = np.clip((hi - mu) / sigma, -_LIMIT, _LIMIT)
    return mu, alpha, beta


def _pdf(z):
    return np.exp(-0.5 * z * z - _LOG_SQRT_2PI)


def clipped_mean(mu, sigma: float, lo: float, hi: float) -> np.ndarray:
    """Mean of ``clip(mu + n, lo, hi)``, n ~ N(0, sigma^2); ``clip(mu)`` when sigma is 0."""
    if sigma <= 0.0:
        return np.clip(np.asarray(mu, dtype=float), lo, hi)
    mu, alpha, beta = _standard(mu, sigma, lo, hi)
    shift = (alpha * ndtr(alpha) + beta * ndtr(-beta) + _pdf(alpha) - _pdf(beta))
    return mu + sigma * shift


def clipped_variance(mu, sigma: float, lo: float, hi: float) -> np.ndarray:
    """Variance of ``clip(mu + n, lo, hi)`` (sigma^2 far from the rails)."""
    if sigma <= 0.0:
        return np.zeros_like(np.asarray(mu, dtype=float))
    mu, alpha, beta = _standard(mu, sigma, lo, hi)
    low, high = ndtr(alpha), ndtr(-beta)
    pa, pb = _pdf(alpha), _pdf(beta)
    second = alpha ** 2 * low + beta ** 2 * high + (1.0 - low - high) + alpha * pa - beta * pb
    shift = alpha * low + beta * high + pa - pb
    return sigma ** 2 * np.maximum(second - shift ** 2, 0.0)


def censored_information(mu, sigma: float, lo: float, hi: float) -> np.ndarray:
    """
    Fisher information about ``mu`` of one clipped reading, in units of 1/sigma^2.

    1 far from the rails; about 0.82 on a rail.  The Cramer-Rao bound of a clipped
    recording weights each sample's sensitivity by it.
    """
    if sigma <= 0.0:
        return np.ones_like(np.asarray(mu, dtype=float))
    mu, alpha, beta = _standard(mu, sigma, lo, hi)
    inside = ndtr(beta) - ndtr(alpha)
    log_pa = -0.5 * alpha ** 2 - _LOG_SQRT_2PI
    log_pb = -0.5 * beta ** 2 - _LOG_SQRT_2PI
    lower = np.exp(2.0 * log_pa - log_ndtr(alpha))
    upper = np.exp(2.0 * log_pb - log_ndtr(-beta))
    return inside + alpha * np.exp(log_pa) - beta * np.exp(log_pb) + lower + upper
