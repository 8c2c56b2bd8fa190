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

"""The clipped-reading formulas against sampling and known values."""

import math

import numpy as np
import pytest

from transelevator_ros.core.censored import (censored_information, clipped_mean,
                                             clipped_variance)


@pytest.mark.parametrize('mu', [-0.01, 0.0, 0.003, 1.0, 1.997, 2.0, 2.02])
def test_the_mean_and_variance_match_a_large_sample(mu):
    sigma, lo, hi = 0.005, 0.0, 2.0
    sample = np.clip(mu + np.random.default_rng(1).normal(0.0, sigma, 400_000), lo, hi)
    assert clipped_mean(mu, sigma, lo, hi) == pytest.approx(sample.mean(), abs=4e-5)
    assert clipped_variance(mu, sigma, lo, hi) == pytest.approx(sample.var(), rel=0.02,
                                                                abs=1e-9)


def test_on_a_rail_the_mean_is_off_by_sigma_over_root_two_pi():
    assert clipped_mean(0.0, 1.0, 0.0, math.inf) == pytest.approx(1.0 / math.sqrt(2 * math.pi))
    assert clipped_mean(5.0, 1.0, -math.inf, 5.0) == pytest.approx(
        5.0 - 1.0 / math.sqrt(2 * math.pi))


def test_without_noise_the_reading_is_the_clipped_output():
    np.testing.assert_array_equal(clipped_mean([-1.0, 0.5, 3.0], 0.0, 0.0, 2.0),
                                  [0.0, 0.5, 2.0])
    assert np.all(clipped_variance([0.5], 0.0, 0.0, 2.0) == 0.0)


def test_the_information_is_one_far_from_the_rails_and_less_on_one():
    far = censored_information(1.0, 0.005, 0.0, 2.0)
    on = censored_information(0.0, 0.005, 0.0, 2.0)
    assert far == pytest.approx(1.0, abs=1e-12)
    # at the rail: 1/2 + phi(0)^2 / (1/2) = 0.5 + 1/pi
    assert on == pytest.approx(0.5 + 1.0 / math.pi, rel=1e-9)
    assert censored_information(-1.0, 0.005, 0.0, 2.0) == pytest.approx(0.0, abs=1e-12)
