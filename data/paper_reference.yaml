# The "measurements" of Rubio et al. (2014), as far as the paper prints them.
# J. de J. Rubio, J. Pacheco, J. H. Perez-Cruz, F. Torres, "Mathematical model with sensor and
# actuator for a transelevator", Neural Computing & Applications 24:277-285 (2014),
# doi 10.1007/s00521-012-1224-7.
#
# The paper prints no time series: only the constant inputs of its experiment, the final
# outputs, and the RMSE of eq. 52.  The validator compares the constant reference against the
# recorded signals over the window, as the paper does (Figs. 6-7).
source: >-
  Rubio, Pacheco, Perez-Cruz, Torres, Neural Comput & Applic 24:277-285 (2014),
  doi 10.1007/s00521-012-1224-7
inputs:
  names: [U1, U2, U3]
  unit: V
  values: [14.0, 10.0, 4.0]
  where: >-
    Table 1 (Vf1 = 14 V, Vf2 = 10 V and "Vf2 = 4 V", a misprint for Vf3: the motor supply
    voltages) and section 5, text on Fig. 6 ("the inputs are 14 V for U1 and U1r, 10 V for U2
    and U2r, and 4 V for U3 and U3r"); applied as constants from t = 0
outputs_final:
  names: [Y1, Y2, Y3]
  unit: V
  values: [2.0216, 2.2796, 1.4921]
  where: >-
    section 5, text on Fig. 6 ("for the output are 2.0216 V for Y1 and Y1r, 2.2796 V for Y2
    and Y2r, and 1.4921 V for Y3 and Y3r"); final values of simulation and experiment
rmse:
  e_u: 0.6553
  e_y: 0.0080
  where: Table 2 ("The RMSE for the errors", eq. 52 with e^2 = e_u^2 and e^2 = e_y^2)
