# Scenario section7.2-sensed.
# Section 7.2's design (control at 0.1 ms, demand every 4 ms, phase leads 9.58 / 49.11 deg,
# friction) with the controllers reading a state estimate instead of the true state (issue 18):
# each mirror has a 16-bit angle encoder over +/-15 deg with 0.5 LSB of noise and an exact
# current sensor, and a steady-state Kalman filter with a constant-torque state (which absorbs
# the Coulomb friction the controller's model lacks).
scanner_run:
  ros__parameters:
    description: "section 7.2 sensed: 16-bit encoders (+/-15 deg, 0.5 LSB noise), Kalman estimators with a torque state, feedback estimate, 2 s"
    duration_s: 2.0
demand_generator:
  ros__parameters:
    sample_period_s: 0.004
    large:
      phase_shift_deg: 9.58
    small:
      phase_shift_deg: 49.11
large_plant:
  ros__parameters:
    mirror: large
    period_s: 0.0001
small_plant:
  ros__parameters:
    mirror: small
    period_s: 0.0001
large_sensor:
  ros__parameters:
    mirror: large
    period_s: 0.0001
    angle_resolution_bits: 16
    angle_range_deg: 15.0
    angle_noise_deg: 0.0002288818359375  # 0.5 LSB = 0.5 * 30 deg / 2^16
    seed: 1
small_sensor:
  ros__parameters:
    mirror: small
    period_s: 0.0001
    angle_resolution_bits: 16
    angle_range_deg: 15.0
    angle_noise_deg: 0.0002288818359375
    seed: 1
large_estimator:
  ros__parameters:
    mirror: large
    disturbance: torque
small_estimator:
  ros__parameters:
    mirror: small
    disturbance: torque
large_controller:
  ros__parameters:
    mirror: large
    control_period_s: 0.0001
    u0_v: 20.0
    feedback: estimate
small_controller:
  ros__parameters:
    mirror: small
    control_period_s: 0.0001
    u0_v: 20.0
    feedback: estimate
