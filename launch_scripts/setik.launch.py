"""ROS 2 launch file for users who have ROS 2: the setik controller, and optionally the
kinematic loopback.

    ros2 launch launch_scripts/setik.launch.py config:=config/jaco2_kinova_driver.yaml
    ros2 launch launch_scripts/setik.launch.py loopback:=true

setik is a plain binary (ros2-client, no ROS build), so it runs as a process; it honours
ROS_DOMAIN_ID and ROS_LOCALHOST_ONLY like any ROS 2 node.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
SETIK = os.environ.get("SETIK_BIN", os.path.join(ROOT, "target", "release", "setik"))


def generate_launch_description():
    config = LaunchConfiguration("config")
    loopback = LaunchConfiguration("loopback")
    return LaunchDescription(
        [
            DeclareLaunchArgument("config", default_value=os.path.join(ROOT, "config", "jaco2_default.yaml")),
            DeclareLaunchArgument("loopback", default_value="false"),
            ExecuteProcess(cmd=[SETIK, "loopback", config], condition=IfCondition(loopback), output="screen"),
            ExecuteProcess(cmd=[SETIK, "run", config], output="screen", sigterm_timeout="5"),
        ]
    )
