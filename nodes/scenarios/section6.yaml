# Scenario section6.
# A ROS 2 parameter file: './scanner sim --scenario NAME' runs it, and each node reads its block with
# 'ros2 run scan_nodes <exe> --ros-args -r __node:=<node> --params-file FILE'. Parameters not given
# keep their defaults ('./scanner sim --scenario NAME --dump-params' prints every one).
scanner_run:
  ros__parameters:
    description: "section 6: large mirror controlled at 4 ms, small mirror dual rate 4/1 ms, u0 = 20 V, friction, no phase shift, 2 s"
    duration_s: 2.0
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
    period_s: 0.001
large_controller:
  ros__parameters:
    mirror: large
    control_period_s: 0.004
    u0_v: 20.0
small_controller:
  ros__parameters:
    mirror: small
    control_period_s: 0.001
    u0_v: 20.0
