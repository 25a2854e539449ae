"""ROS 2 launch file for users who have ROS 2: the setik controller, and optionally the
kinematic loopback.

    ros2 launch setik setik.launch.py config:=/path/to/config.yaml      # installed with colcon
    ros2 launch launch_scripts/setik.launch.py loopback:=true            # from the source tree

The binary is found in the package's lib/setik/ when it is installed (colcon build), else in the
source tree's target/release/ (SETIK_BIN overrides both); the default configuration comes from
the same place. setik is a plain binary (ros2-client, no ROS build), so it runs as a process; it
honours ROS_DOMAIN_ID and the discovery range like any ROS 2 node.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration

HERE = os.path.dirname(os.path.abspath(__file__))


def _installed():
    """(binary, share folder) of the installed package, or None from a source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory
    except ImportError:
        return None
    try:
        return (os.path.join(get_package_prefix("setik"), "lib", "setik", "setik"), get_package_share_directory("setik"))
    except PackageNotFoundError:
        return None


def _paths():
    installed = _installed()
    if installed and os.path.exists(installed[0]):
        binary, share = installed
    else:
        share = os.path.abspath(os.path.join(HERE, ".."))
        binary = os.path.join(share, "target", "release", "setik")
    return os.environ.get("SETIK_BIN", binary), share


def generate_launch_description():
    binary, share = _paths()
    config = LaunchConfiguration("config")
    loopback = LaunchConfiguration("loopback")
    return LaunchDescription(
        [
            DeclareLaunchArgument("config", default_value=os.path.join(share, "config", "jaco2_default.yaml")),
            DeclareLaunchArgument("loopback", default_value="false"),
            ExecuteProcess(cmd=[binary, "loopback", config], condition=IfCondition(loopback), output="screen"),
            ExecuteProcess(cmd=[binary, "run", config], output="screen", sigterm_timeout="5"),
        ]
    )
