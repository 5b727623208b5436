# Scenario sine-0.1ms-u10-linear.
# A ROS 2 parameter file: './scanner sim --scenario NAME' runs it, and each node reads its block with
# 'ros2 run scan_nodes <exe> --ros-args -r __node:=<node> --params-file FILE'. Parameters not given
# keep their defaults ('./scanner sim --scenario NAME --dump-params' prints every one).
scanner_run:
  ros__parameters:
    description: "sections 4.2.3.2/5.1.2.2: sine tracking, demand every 0.1 ms, control every 0.1 ms, u0 = 10 V, linear plants"
    duration_s: 1.0
demand_generator:
  ros__parameters:
    sample_period_s: 0.0001
large_plant:
  ros__parameters:
    mirror: large
    period_s: 0.0001
    friction_tc_nm: 0.0
small_plant:
  ros__parameters:
    mirror: small
    period_s: 0.0001
    friction_tc_nm: 0.0
large_controller:
  ros__parameters:
    mirror: large
    control_period_s: 0.0001
    u0_v: 10.0
small_controller:
  ros__parameters:
    mirror: small
    control_period_s: 0.0001
    u0_v: 10.0
