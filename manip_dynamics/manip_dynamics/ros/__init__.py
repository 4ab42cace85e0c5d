"""The ROS 2 side of manip_dynamics: the node and what it serves (imports rclpy).

:mod:`.node` (the node: wiring and main()), :mod:`.parameters` (the one table of
parameters), :mod:`.robot` (building a robot from a description, warm-up, the
description loader), :mod:`.services` and :mod:`.outputs` (what the node computes,
as plain functions), :mod:`.estimator` (external torques, wrench and contact).
The rest of :mod:`manip_dynamics` is the numpy library.
"""
