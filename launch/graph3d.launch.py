"""The 3D graph: ``graph2d.launch.py`` with this package's ``config/graph3d.yaml``.

    ros2 launch turbswim_ros graph3d.launch.py [num_shards:=2] [controller:=external]
        [external_controller:=naive_controller]
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration

PACKAGE = "turbswim_ros"


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    arguments = {"params_file": os.path.join(share, "config", "graph3d.yaml"), "num_shards": "2",
                 "controller": "", "external_controller": "", "output_dir": ""}
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=value) for name, value in arguments.items()]
        + [IncludeLaunchDescription(
            PythonLaunchDescriptionSource(os.path.join(share, "launch", "graph2d.launch.py")),
            launch_arguments={name: LaunchConfiguration(name) for name in arguments}.items())])
