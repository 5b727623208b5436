# Scenario square-u10.
# A ROS 2 parameter file: './scanner sim --scenario NAME' runs it, and each node reads its block with
# 'ros2 run scan_nodes <exe> --ros-args -r __node:=<node> --params-file FILE'. Parameters not given
# keep their defaults ('./scanner sim --scenario NAME --dump-params' prints every one).
scanner_run:
  ros__parameters:
    description: "section 4.2 (Figures 33-34): large mirror square wave 8.35 deg 2.5 Hz, 1 ms control, u0 = 10 V, friction"
    duration_s: 1.0
demand_generator:
  ros__parameters:
    sample_period_s: 0.001
    large:
      waveform: square
      amplitude_deg: 8.35
large_plant:
  ros__parameters:
    mirror: large
    period_s: 0.001
small_plant:
  ros__parameters:
    mirror: small
    period_s: 0.001
large_controller:
  ros__parameters:
    mirror: large
    control_period_s: 0.001
    u0_v: 10.0
small_controller:
  ros__parameters:
    mirror: small
    control_period_s: 0.001
    u0_v: 10.0
