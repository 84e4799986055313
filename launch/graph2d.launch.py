"""Start the turbswim_ros node graph with ``ros2 launch`` (a full ROS 2 install with launch_ros).

    ros2 launch turbswim_ros graph2d.launch.py [num_shards:=2] [controller:=external]
        [external_controller:=naive_controller] [params_file:=/path/to/params.yaml]
        [output_dir:=runs/graph2d]

The same processes as ``python -m turbswim_ros.cli.launch_graph`` (which also
works without ``ros2``): ``flow_solver``, ``swimmer_0`` … ``swimmer_{N-1}``,
``learner`` and, only with ``external_controller:=naive_controller``, the example
controller (with ``controller:=external`` the shards otherwise wait for yours); every
node reads ``params_file`` (default: this package's ``config/graph2d.yaml``).
The launch ends when every node has exited: at the end of the run each node
exits by itself (status 0). If a node fails (non-zero status, e.g. 2 for an
invalid parameter, 1 for a timeout naming what it waited for), the others are
stopped and ``ros2 launch`` exits with status 1, naming the node. Ctrl-C
reaches every node, which stops at its next safe point (the learner closes
its MCAP log and writes the run folder). Every node gets the graph's Fast DDS
profile (``turbswim_ros.dds_profile``: a node paused shorter than
``graph.timeout_s`` loses no message), unless ``FASTDDS_DEFAULT_PROFILES_FILE``
is set already.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "turbswim_ros"
DEFAULT_CONFIG = "graph2d.yaml"


def _graph(context, *args, **kwargs):
    params_file = LaunchConfiguration("params_file").perform(context)
    num_shards = int(LaunchConfiguration("num_shards").perform(context))
    controller = LaunchConfiguration("controller").perform(context)
    output_dir = LaunchConfiguration("output_dir").perform(context)
    external_controller = LaunchConfiguration("external_controller").perform(context)
    common = {"num_shards": num_shards}
    if controller:
        common["swimmers.controller"] = controller
    environment = _dds_environment(params_file, output_dir)

    def node(executable, name, **extra):
        return Node(package=PACKAGE, executable=executable, name=name, output="screen",
                    parameters=[params_file, {**common, **extra}], additional_env=environment)

    nodes = [node("flow_solver", "flow_solver")]
    nodes += [node("swimmer", f"swimmer_{k}", shard_id=k) for k in range(num_shards)]
    learner = node("learner", "learner", **({"output_dir": output_dir} if output_dir else {}))
    nodes.append(learner)
    if external_controller:
        nodes.append(node(external_controller, external_controller))
    watched = list(nodes)
    nodes += [RegisterEventHandler(OnProcessExit(target_action=n, on_exit=_stop_on_failure)) for n in watched]
    return nodes


def _dds_environment(params_file, output_dir):
    """The graph's Fast DDS profile (a participant lease of 2·graph.timeout_s, turbswim_ros.dds_profile),
    written beside the run's output (or in a temporary folder), as launch_graph gives it."""
    import tempfile
    from pathlib import Path

    from turbswim_ros.core.run_file import load_run_file
    from turbswim_ros.dds_profile import profile_environment, write_dds_profile

    timeout_s = load_run_file(params_file, []).resolved["graph"]["timeout_s"]
    folder = Path(output_dir) if output_dir else Path(tempfile.mkdtemp(prefix="turbswim-dds-"))
    folder.mkdir(parents=True, exist_ok=True)
    return profile_environment(write_dds_profile(folder, timeout_s))


def _stop_on_failure(event, context):
    """A node that exits non-zero (outside a shutdown) ends the launch with an error naming it."""
    if event.returncode != 0 and not context.is_shutdown:
        # An exception here makes launch stop every other node and return status 1.
        name = event.action.node_name.rsplit("/", 1)[-1]
        raise RuntimeError(f"node {name} exited with status {event.returncode} (2: invalid "
                           "parameter, 1: error; its message is above); the other nodes are stopped")
    return None


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), "config", DEFAULT_CONFIG)
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=config,
                              description="ROS parameter file read by every node"),
        DeclareLaunchArgument("num_shards", default_value="2", description="number of swimmer shards"),
        DeclareLaunchArgument("controller", default_value="",
                              description="override swimmers.controller (adversarial_q, naive, external)"),
        DeclareLaunchArgument("external_controller", default_value="",
                              description="with controller:=external, also start this example "
                              "controller (naive_controller); default: none, you run your own"),
        DeclareLaunchArgument("output_dir", default_value="",
                              description="run folder of the learner (default: run.output/run.name)"),
        OpaqueFunction(function=_graph),
    ])
