"""Start the turbswim_ros node graph with ``ros2 launch`` (a full ROS 2 install with launch_ros).

    ros2 launch turbswim_ros graph2d.launch.py [num_shards:=2] [controller:=external]
        [params_file:=/path/to/params.yaml] [output_dir:=runs/graph2d]

The same processes as ``python -m turbswim_ros.cli.launch_graph`` (which also
works without ``ros2``): ``flow_solver``, ``swimmer_0`` … ``swimmer_{N-1}``,
``learner`` and, with ``controller:=external``, ``naive_controller``; every
node reads ``params_file`` (default: this package's ``config/graph2d.yaml``).
The launch ends when the learner exits (the run is over, or it failed).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "turbswim_ros"
DEFAULT_CONFIG = "graph2d.yaml"


def _graph(context, *args, **kwargs):
    params_file = LaunchConfiguration("params_file").perform(context)
    num_shards = int(LaunchConfiguration("num_shards").perform(context))
    controller = LaunchConfiguration("controller").perform(context)
    output_dir = LaunchConfiguration("output_dir").perform(context)
    common = {"num_shards": num_shards}
    if controller:
        common["swimmers.controller"] = controller

    def node(executable, name, **extra):
        return Node(package=PACKAGE, executable=executable, name=name, output="screen",
                    parameters=[params_file, {**common, **extra}])

    nodes = [node("flow_solver", "flow_solver")]
    nodes += [node("swimmer", f"swimmer_{k}", shard_id=k) for k in range(num_shards)]
    learner = node("learner", "learner", **({"output_dir": output_dir} if output_dir else {}))
    nodes.append(learner)
    if controller == "external":
        nodes.append(node("naive_controller", "naive_controller"))
    nodes.append(RegisterEventHandler(OnProcessExit(target_action=learner,
                                                    on_exit=[EmitEvent(event=Shutdown())])))
    return nodes


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), "config", DEFAULT_CONFIG)
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=config,
                              description="ROS parameter file read by every node"),
        DeclareLaunchArgument("num_shards", default_value="2", description="number of swimmer shards"),
        DeclareLaunchArgument("controller", default_value="",
                              description="override swimmers.controller (adversarial_q, naive, external)"),
        DeclareLaunchArgument("output_dir", default_value="",
                              description="run folder of the learner (default: run.output/run.name)"),
        OpaqueFunction(function=_graph),
    ])
