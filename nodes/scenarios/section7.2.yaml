# Scenario section7.2.
# A ROS 2 parameter file: './scanner sim --scenario NAME' runs it, and each node reads its block with
# 'ros2 run scan_nodes <exe> --ros-args -r __node:=<node> --params-file FILE'. Parameters not given
# keep their defaults ('./scanner sim --scenario NAME --dump-params' prints every one).
scanner_run:
  ros__parameters:
    description: "section 7.2: control at 0.1 ms, demand every 4 ms, phase leads 9.58 / 49.11 deg, friction, 2 s"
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
large_controller:
  ros__parameters:
    mirror: large
    control_period_s: 0.0001
    u0_v: 20.0
small_controller:
  ros__parameters:
    mirror: small
    control_period_s: 0.0001
    u0_v: 20.0
