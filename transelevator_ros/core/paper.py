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
Every number Rubio et al. (2014) print, in one place: Table 1, Fig. 6, Table 2, section 6.

J. de J. Rubio, J. Pacheco, J. H. Perez-Cruz, F. Torres, "Mathematical model with sensor and
actuator for a transelevator", Neural Computing & Applications 24:277-285 (2014),
doi 10.1007/s00521-012-1224-7.  Everything else in the package (the parameter defaults, the
validator's paper reference, the analysis) reads these names; docs/model.md explains each
value and the misprints.  No rclpy, no numpy: plain numbers.
"""

from typing import Dict, NamedTuple, Tuple

CITATION = ('J. de J. Rubio, J. Pacheco, J. H. Perez-Cruz, F. Torres, "Mathematical model with '
            'sensor and actuator for a transelevator", Neural Comput & Applic 24:277-285 '
            '(2014), doi 10.1007/s00521-012-1224-7')


class Table1Axis(NamedTuple):
    """Table 1 of the paper for one link, SI units (the printed mH are converted to H)."""

    motor_resistance: float   # Rm, ohm
    circuit_resistance: float  # Rc, ohm
    inductance: float         # L, H
    torque_constant: float    # km, printed N m/A, used as N/A on a prismatic link (eq. 23)
    back_emf_constant: float  # kb, V s/rad
    mass: float               # moved mass: m13, m23, m3 (kg; cumulative, eqs. 12-15)
    pot_max_angle: float      # thmax, rad
    travel: float             # xmax, zmax, ymax, m
    pot_max_voltage: float    # Vomax, V


TABLE1: Dict[str, Table1Axis] = {
    'x': Table1Axis(22.8, 1.0, 42.5e-3, 10.0, 27.50, 2.9020, 12.56, 0.45, 2.36),
    # km2: the scraped text reads "1 9 103 Nm/A", i.e. 1 x 10^3 (a lost multiplication sign,
    # no minus in the exponent).  The section-6 polynomial is det(sI - A) for this value and
    # Fig. 6's Y2 = 2.2796 V needs a lift that rises: docs/model.md, "Misprints".
    'z': Table1Axis(125.5, 1.0, 96.1e-3, 1.0e3, 0.014, 0.5480, 42.4115, 0.29, 2.3),
    'y': Table1Axis(17.0, 1.0, 29.9e-3, 1.0, 0.26, 0.150, 10.9956, 0.23, 2.0),
}
"""Table 1 per axis (x = link 1 travel, z = link 2 lift, y = link 3 fork)."""

GRAVITY = 9.81
"""m/s^2: g of eq. 44 (the paper names g but prints no value; 9.81 is the usual one)."""

SENSOR_SUPPLY_VOLTAGE = 5.0
"""V1 = V2 = V3 of Table 1: the supply of the potentiometer dividers (Fig. 2)."""

EXPERIMENT_INPUTS: Tuple[float, float, float] = (14.0, 10.0, 4.0)
"""U1..U3 = Vf1..Vf3 (V): Table 1 ("Vf2 = 4 V" there is a misprint for Vf3) and section 5."""

FIG6_FINAL_OUTPUTS: Tuple[float, float, float] = (2.0216, 2.2796, 1.4921)
"""Y1..Y3 (V) that simulation and experiment both reach in Fig. 6 (section 5 text)."""

TABLE2_RMSE: Dict[str, float] = {'e_u': 0.6553, 'e_y': 0.0080}
"""Table 2: RMSE of eq. 52 for the input errors e_u and the output errors e_y."""

SECTION6_POLYNOMIAL: Tuple[float, ...] = (
    1.0, 2478.3, 1.9706e6, 6.1353e8, 6.7166e10, 1.7440e12, 7056e12, 0.0, 0.0, 0.0)
"""det(sI - A) as printed in section 6, s^9 .. s^0 (7056e12 as printed; 6.7056e12 from A)."""

SECTION6_ROOTS: Tuple[complex, ...] = (
    complex(-337.37, 285.77), complex(-337.37, -285.77),
    complex(103.34, 167.10), complex(103.34, -167.10),
    complex(-1279.4, 0.0), complex(-730.88, 0.0), 0j, 0j, 0j)
"""The roots section 6 prints for its polynomial (its 'system eigenvalues')."""

WHERE = {
    'table1': 'Table 1 (section 5); km2 read as 1 x 10^3 N/A, see docs/model.md',
    'inputs': ('Table 1 (Vf1 = 14 V, Vf2 = 10 V and "Vf2 = 4 V", a misprint for Vf3) and '
               'section 5, text on Fig. 6 ("the inputs are 14 V for U1 and U1r, 10 V for U2 '
               'and U2r, and 4 V for U3 and U3r"); constants from t = 0'),
    'outputs_final': ('section 5, text on Fig. 6 ("for the output are 2.0216 V for Y1 and Y1r, '
                      '2.2796 V for Y2 and Y2r, and 1.4921 V for Y3 and Y3r"); final values of '
                      'simulation and experiment'),
    'rmse': 'Table 2 ("The RMSE for the errors", eq. 52 with e^2 = e_u^2 and e^2 = e_y^2)',
    'polynomial': 'section 6, det(sI - A) = 0 with the values of Table 1',
    'roots': 'section 6, the roots of that polynomial',
}
"""Where in the paper each group of numbers is printed."""
