# Table 1 with km2 = 1e3 N/A instead of 1e-3 (the only change from transelevator.yaml).
# The scraped Table 1 prints "km2 = 1 9 103": the sign of the exponent is lost. The paper's
# section 6 characteristic polynomial is det(sI - A) for km2 = 1e3 (its s^8..s^4 coefficients
# agree to 2.6e-5; see docs/paper-reproduction.md and `analyze --params` on this file), while
# the literal 1e-3 of MODEL.md leaves the lift unable to lift itself.
# Use: sim_node --ros-args --params-file config/transelevator_km2_1e3.yaml
transelevator_sim:
  ros__parameters:
    x:
      motor_resistance: 22.8
      circuit_resistance: 1.0
      inductance: 0.0425
      torque_constant: 10.0
      back_emf_constant: 27.5
      mass: 2.902
      pot_max_angle: 12.56
      travel: 0.45
      pot_max_voltage: 2.36
    z:
      motor_resistance: 125.5
      circuit_resistance: 1.0
      inductance: 0.0961
      torque_constant: 1000.0
      back_emf_constant: 0.014
      mass: 0.548
      pot_max_angle: 42.4115
      travel: 0.29
      pot_max_voltage: 2.3
    y:
      motor_resistance: 17.0
      circuit_resistance: 1.0
      inductance: 0.0299
      torque_constant: 1.0
      back_emf_constant: 0.26
      mass: 0.15
      pot_max_angle: 10.9956
      travel: 0.23
      pot_max_voltage: 2.0
    gravity: 9.81
    output_map: sensor
    initial_position:
    - 0.0
    - 0.0
    - 0.0
    physics_rate: 1000.0
    publish_rate: 100.0
    command_timeout: 0.5
    voltage_limit:
    - 24.0
    - 24.0
    - 24.0
    sensor_noise_std: 0.0
    adc_bits: 0
    seed: 0
    real_time_factor: 1.0
    publish_clock: false
    joint_names:
    - x_travel
    - z_lift
    - y_fork
    diagnostics_rate: 1.0
