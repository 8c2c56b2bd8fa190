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
The Python packages each validator feature needs, checked at start (no rclpy).

All are declared in setup.py, package.xml and requirements/runtime.txt; an install that
lacks one (a partial venv, a colcon workspace without rosdep) gets one line naming the
package and how to install it, and the run stops before it records anything.
"""

import importlib.util
from typing import Iterable, List, Tuple

FEATURES = {
    'recording': (('rosbags', 'rosbags'),),
    'bag': (('mcap', 'mcap'), ('rosbags', 'rosbags'), ('yaml', 'PyYAML')),
    'figure': (('matplotlib', 'matplotlib'),),
    'bag_reference': (('rosbags', 'rosbags'),),
}
"""Feature: (import name, PyPI distribution) of each package it needs."""

SWITCH = {'bag': 'write_bag:=false', 'figure': 'write_figure:=false',
          'bag_reference': 'reference:=paper (or a CSV file)'}
"""The parameter that does without the feature."""


def missing(features: Iterable[str]) -> List[Tuple[str, str, str]]:
    """
    Return (feature, import name, distribution) of every package that is not installed.

    Found without importing (a start that stays quick: matplotlib is imported only when a
    figure is drawn).
    """
    return [(feature, module, distribution) for feature in features
            for module, distribution in FEATURES[feature]
            if importlib.util.find_spec(module) is None]


def explain(feature: str, module: str, distribution: str) -> str:
    """Return one line: what is missing, how to install it, how to do without."""
    without = f' (or {SWITCH[feature]})' if feature in SWITCH else ''
    return (f'the validator feature "{feature}" needs the Python package {distribution} '
            f'(import {module}), which is not installed: pip install {distribution}'
            f'{without}')
