# The default robot of the demo: the PUMA 560 in config/puma560.urdf.
#   ros2 run manip_dynamics manip_dynamics_node --ros-args --params-file puma560.yaml
# runs the PUMA by itself: the URDF is read from the installed package (make run does this).
/**:
  ros__parameters:
    # Empty: the URDF is the file below (robot_description, if given, wins over it).
    robot_description: ""
    # The shipped URDF, found through the ament index (the package's share directory).
    robot_description_file: "package://manip_dynamics/config/puma560.urdf"
    # DH frame 0, at the shoulder.
    base_link: "base_link"
    # The URDF has two leaves (tool0 and camera_link, fixed to link5): name the tool frame.
    tip_link: "tool0"
    # Gravity [m/s^2] in base_link axes: z is up.
    gravity: [0.0, 0.0, -9.80665]
    # Rotor inertia at the joints, Jm * G^2, of the same published PUMA 560 model
    # (P. Corke's Robotics Toolbox, mdl_puma560) [kg m^2].
    actuator_inertia: [0.7840, 2.3248, 0.5769, 0.1908, 0.1707, 0.1941]
