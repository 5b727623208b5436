"""ros2 launch scan_nodes scanner.launch.py scenario:=NAME [params_file:=F] [namespace:=NS] [bag:=DIR] [use_sim_time:=false]

Starts the nodes './scanner sim --processes' starts, with the same names, namespaces and
parameters: both take them from scan_nodes.sim.launch_plan. The recorder runs when bag:= names
a new bag directory. With use_sim_time (the default, as in a --processes run) the nodes follow
/clock, which something must publish; use_sim_time:=false runs them on the wall clock.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from scan_nodes.sim.launch_plan import plan_for_launch

ARGUMENTS = {
    "scenario": ("section7.2", "a shipped scenario's name, or a parameter file"),
    "params_file": ("", "a ROS 2 parameter file layered over the scenario"),
    "namespace": ("", "the ROS namespace of every node and topic (e.g. /sc1)"),
    "bag": ("", "record to this new bag directory (default: no recorder)"),
    "use_sim_time": ("true", "follow /clock (true) or the wall clock (false)"),
}


def _nodes(context):
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    plan = plan_for_launch(value["scenario"], value["params_file"], value["namespace"], value["bag"],
                           use_sim_time=value["use_sim_time"].lower() in ("true", "1", "yes", "on"))
    return [
        Node(package="scan_nodes", executable=node.executable, name=node.name, namespace=node.namespace or None,
             arguments=list(node.arguments), output="screen")
        for node in plan
    ]


def generate_launch_description():
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=_nodes)])
