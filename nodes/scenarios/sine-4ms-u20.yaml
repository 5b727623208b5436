# Scenario sine-4ms-u20.
# A ROS 2 parameter file: './scanner sim --scenario NAME' runs it, and each node reads its block with
# 'ros2 run scan_nodes <exe> --ros-args -r __node:=<node> --params-file FILE'. Parameters not given
# keep their defaults ('./scanner sim --scenario NAME --dump-params' prints every one).
scanner_run:
  ros__parameters:
    description: "sections 4.2.3.2/5.1.2.2: sine tracking, demand every 4 ms, control every 4 ms, u0 = 20 V, friction"
    duration_s: 1.0
demand_generator:
  ros__parameters:
    sample_period_s: 0.004
large_plant:
  ros__parameters:
    mirror: large
    period_s: 0.004
small_plant:
  ros__parameters:
    mirror: small
    period_s: 0.004
large_controller:
  ros__parameters:
    mirror: large
    control_period_s: 0.004
    u0_v: 20.0
small_controller:
  ros__parameters:
    mirror: small
    control_period_s: 0.004
    u0_v: 20.0
