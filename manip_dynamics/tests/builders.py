"""Shared builders of test inputs: the package's config files and JointState messages.

Imported by library tests and ROS tests alike, so nothing here imports rclpy or a message
package at module level (:func:`joint_state` imports sensor_msgs when called).
"""

import pathlib

#: The package's config/ folder (robot URDFs and parameter files it ships).
CONFIG = pathlib.Path(__file__).resolve().parent.parent / "config"


def config_text(name):
    """Return the text of the file ``name`` shipped in config/ (e.g. "puma560.urdf")."""
    return (CONFIG / name).read_text()


def joint_state(names, positions, velocities=(), stamp=(0, 0)):
    """Return a sensor_msgs/JointState with these names, positions [rad or m] and velocities.

    stamp: (sec, nanosec) of header.stamp. Values go through float(): a generated float64
    field reads any other object's bits as garbage unless ROS_PYTHON_CHECK_FIELDS=1.
    """
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    return msg
