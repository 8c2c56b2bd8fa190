/**:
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
    payload_mass: 0.0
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
    publish_clock: true
    lockstep: false
    command_reliability: reliable
    publish_axis_topics: true
    joint_names:
    - x_travel
    - z_lift
    - y_fork
    diagnostics_rate: 1.0
    max_lag: 1.0
    max_lookahead: 3600.0
    stall_warning: 10.0
    publish_robot_description: true
    publish_markers: true
    markers_rate: 10.0
    faults: ''
