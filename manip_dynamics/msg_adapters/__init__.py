"""Conversions between ROS messages and numpy: the only bridge between the two.

Installed as ``manip_dynamics.msg_adapters`` (the folder sits beside the
library's in the source tree). The node (manip_dynamics.ros) uses these; the
numpy library never sees a message. Every float written into a message is a
Python float.
"""
