# Every parameter of the manip_dynamics node, with its default.
#   ros2 run manip_dynamics manip_dynamics_node --ros-args --params-file manip_dynamics.yaml
# "/**" matches the node under any namespace (e.g. two arms: /left/manip_dynamics, /right/...).
/**:
  ros__parameters:
    # URDF XML of the robot (what robot_state_publisher holds). Empty: the node subscribes to
    # the robot_description topic (std_msgs/String, reliable, transient_local) instead.
    # A new valid description replaces the model atomically; an invalid one is refused and
    # the old model stays.
    robot_description: ""
    # Robot description file, used while robot_description is empty: a path (relative to the
    # working directory), a file:// URI or package://PACKAGE/path (PACKAGE's share directory
    # from the ament index, as URDFs name their meshes). A name ending in .xacro is expanded
    # by xacro in a child process (as the user nobody when the node is root; a .xacro is
    # code: who may set this parameter may run it; docs/node.md). Precedence: robot_description (the XML), then this file,
    # then the robot_description topic. A change re-reads the file; a missing or unreadable
    # file is refused with the path and the reason, and the old model stays.
    robot_description_file: ""
    # xacro arguments of a .xacro robot_description_file, each "name:=value" (xacro's
    # $(arg name)). Default: none. Like actuator_inertia, an empty list cannot be written in
    # a parameter file: leave it out, or e.g.
    # xacro_arguments: ["tool_length:=0.1"]
    # Largest robot description accepted [bytes] (the parameter, a file, xacro's expansion
    # or the topic's message), 32 MiB by default; larger ones are refused before parsing.
    max_description_bytes: 33554432
    # Limit of one xacro expansion [s], > 0: the CPU time of the child process xacro runs in
    # and the wall-clock time the node waits for it (while it waits, for a parameter change,
    # it answers nothing else). Above it xacro is stopped and the file refused.
    xacro_timeout: 10.0
    # Base of the kinematic chain. Empty: the URDF root link.
    base_link: ""
    # Tip of the chain, the notes' T6 (ee_pose, the Jacobians and twists are of this link).
    # Empty: the single leaf below base_link; a tree with several leaves needs a name.
    tip_link: ""
    # Gravity vector [m/s^2] in base_link axes, exactly 3 values.
    gravity: [0.0, 0.0, -9.80665]
    # Actuator (rotor) inertia I_a per chain joint, in chain order [kg m^2, or kg for a
    # prismatic joint]: adds I_a * qdd to the inverse dynamics. Default: none (zeros).
    # ROS parameter files cannot hold an empty list, so give one value per joint or leave it
    # out, e.g. for a six-joint arm:
    # actuator_inertia: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # /diagnostics (1 Hz) is WARN while the tip Jacobian is near a singularity: its smallest
    # singular value divided by its largest (1 / condition number, scale-free) is below this.
    # A number in (0, 1).
    singularity_warning: 0.02
    # ~/markers: the velocity ellipsoid's semi-axes are the tip speeds [m/s] a unit
    # joint-rate vector gives along its principal axes; drawn as marker_scale metres per m/s
    # (RViz SPHERE scale = full diameter, so scale = 2 * sigma_i * marker_scale). > 0.
    marker_scale: 1.0
    # ~/markers: metres drawn per newton for the force ellipsoid (semi-axes 1/sigma_i) and the
    # estimated external force arrow. > 0.
    force_marker_scale: 0.1
    # Gain K_O [1/s] of the external-torque observer (~/external_torques, ~/external_wrench,
    # ~/external_wrench_tool, ~/contact): a first-order low pass of the external joint torques
    # with time constant 1/K_O (50: 20 ms, settled within a few percent after 0.1 s).
    # 0.0 turns the estimator off. A change restarts the observer from zero.
    observer_gain: 50.0
    # Contact threshold [N m, or N for a prismatic joint]: ~/contact is true while any
    # |external torque| exceeds it. One value for every chain joint, or one per joint in
    # chain order. Default: none (no contact detection; ROS parameter files cannot hold an
    # empty list, so leave it out), e.g. contact_threshold: [5.0]
    # contact_threshold: [5.0]
    # Acceleration limit per chain joint [rad/s^2, or m/s^2 for a prismatic joint], in chain
    # order: ~/retime_trajectory keeps |qdd| within acceleration_scaling times these (URDFs
    # carry no acceleration limits). Default: none; give one value (> 0) per joint, e.g.
    # acceleration_limits: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
    # Most points a trajectory may have: ~/check_trajectory's request, ~/retime_trajectory's
    # waypoints and its reply's points; larger ones are refused by name. An integer >= 2.
    max_trajectory_points: 100000
    # Seconds of joint_states kept for ~/identify_payload (the samples carrying position,
    # velocity and effort of every chain joint, with their stamps); a new model or payload
    # empties it. 0.0: none kept. At most 600.
    identification_buffer: 30.0
