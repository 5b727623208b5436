# Scenario damped-positioning-u20.
# A ROS 2 parameter file: './scanner sim --scenario NAME' runs it, and each node reads its block with
# 'ros2 run scan_nodes <exe> --ros-args -r __node:=<node> --params-file FILE'. Parameters not given
# keep their defaults ('./scanner sim --scenario NAME --dump-params' prints every one).
scanner_run:
  ros__parameters:
    description: "section 4.1: large mirror with damping x10, positioning to 8.35 deg at 1 ms, u0 = 20 V, friction"
    duration_s: 0.3
demand_generator:
  ros__parameters:
    sample_period_s: 0.001
    large:
      waveform: constant
      amplitude_deg: 8.35
    small:
      waveform: constant
      amplitude_deg: 3.57
large_plant:
  ros__parameters:
    mirror: large
    period_s: 0.001
    design: damped
small_plant:
  ros__parameters:
    mirror: small
    period_s: 0.001
large_controller:
  ros__parameters:
    mirror: large
    control_period_s: 0.001
    u0_v: 20.0
    design: damped
small_controller:
  ros__parameters:
    mirror: small
    control_period_s: 0.001
    u0_v: 20.0
