# How good must the sensing be for section 7.2's design (issue 18)? The controllers read a Kalman
# estimate (16 bits in the base scenario) instead of the true state: each mirror's angle encoder has
# 8 to 20 bits over +/-15 deg with 0.5 LSB of Gaussian noise; the current sensor is exact (the
# issue's design) or absent (then the estimator has the angle alone). The
# estimator has no disturbance state or a constant-torque state; 'true state' is the report's loop
# (the controllers read the plant's state; the encoder axis does not change it: the reference line).
# The aircraft's vibration: none, or a 0.005 N m sine at 50 Hz on each mirror. Every point over 8
# noise seeds (the loop chatters: one seed can mislead); the summary states, from the median and the
# 95 % quantile over the seeds, the coarsest encoder from which on the scan's steady RMS distance
# (and each mirror's steady RMS error against its ideal sinusoid) stays within 10 % of the true-state run.
description: "encoder bits {8..20} x estimator {no torque state, torque state, true state} x current sensor {exact, none} x disturbance {off, 0.005 N m 50 Hz}, 8 noise seeds, section 7.2's design"
base: section7.2-sensed
duration_s: 1.0
grid:
  encoder:
    "8 bit":
      large_sensor.angle_resolution_bits: 8
      small_sensor.angle_resolution_bits: 8
      large_sensor.angle_noise_deg: 0.05859375
      small_sensor.angle_noise_deg: 0.05859375
    "10 bit":
      large_sensor.angle_resolution_bits: 10
      small_sensor.angle_resolution_bits: 10
      large_sensor.angle_noise_deg: 0.0146484375
      small_sensor.angle_noise_deg: 0.0146484375
    "12 bit":
      large_sensor.angle_resolution_bits: 12
      small_sensor.angle_resolution_bits: 12
      large_sensor.angle_noise_deg: 0.003662109375
      small_sensor.angle_noise_deg: 0.003662109375
    "14 bit":
      large_sensor.angle_resolution_bits: 14
      small_sensor.angle_resolution_bits: 14
      large_sensor.angle_noise_deg: 0.00091552734375
      small_sensor.angle_noise_deg: 0.00091552734375
    "16 bit":
      large_sensor.angle_resolution_bits: 16
      small_sensor.angle_resolution_bits: 16
      large_sensor.angle_noise_deg: 0.0002288818359375
      small_sensor.angle_noise_deg: 0.0002288818359375
    "20 bit":
      large_sensor.angle_resolution_bits: 20
      small_sensor.angle_resolution_bits: 20
      large_sensor.angle_noise_deg: 1.430511474609375e-05
      small_sensor.angle_noise_deg: 1.430511474609375e-05
  estimator:
    "no torque state":
      large_controller.feedback: estimate
      small_controller.feedback: estimate
      large_estimator.disturbance: none
      small_estimator.disturbance: none
    "torque state":
      large_controller.feedback: estimate
      small_controller.feedback: estimate
      large_estimator.disturbance: torque
      small_estimator.disturbance: torque
    "true state":
      large_controller.feedback: state
      small_controller.feedback: state
      large_estimator.disturbance: none
      small_estimator.disturbance: none
  current:
    "exact": {large_sensor.measure_current: true, small_sensor.measure_current: true}
    "none": {large_sensor.measure_current: false, small_sensor.measure_current: false}
  disturbance:
    "off": {large_plant.disturbance_sine_nm: 0.0, small_plant.disturbance_sine_nm: 0.0, large_plant.disturbance_sine_hz: 50.0, small_plant.disturbance_sine_hz: 50.0}
    "0.005 N m 50 Hz": {large_plant.disturbance_sine_nm: 0.005, small_plant.disturbance_sine_nm: 0.005, large_plant.disturbance_sine_hz: 50.0, small_plant.disturbance_sine_hz: 50.0}
monte_carlo:
  samples: 8
  seed: 20261218
  params:
    large_sensor.seed: {integers: [0, 2147483647]}
    small_sensor.seed: {integers: [0, 2147483647]}
metrics:
  - scan.steady.rms_m
  - mirrors.large.error_vs_ideal.rms_deg
  - mirrors.small.error_vs_ideal.rms_deg
  - mirrors.large.estimation_error.angle.steady.rms_deg
  - mirrors.small.estimation_error.angle.steady.rms_deg
threshold:
  axis: encoder
  reference: {estimator: "true state"}
  within: 0.10
  metrics:
    - scan.steady.rms_m
    - mirrors.large.error_vs_ideal.rms_deg
    - mirrors.small.error_vs_ideal.rms_deg
