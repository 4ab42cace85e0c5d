"""Compile every kernel once so that the node and the library start without compiling.

Run by scripts/setup.sh (so by make setup, test, demo, run). When any kernels/*.py changed
since the last fill (kernels/cache.py's stamp), the package's numba cache is cleared first:
numba keys a cached kernel on its own file only, and the kernels inline helpers of other
files. Then one call of every library function that reaches a kernel, on the shipped PUMA 560
(numba specializes on types, not sizes: one model suffices), single state and batched, and
the node's own warm-up (every output and service), the two in two processes, then once
more in this one to fill what either's index write dropped. Says, before it starts, what it does
and about how long it takes, and when it is done how long it took; nothing when the cache is
filled already. The node's own "compiling the kernels" warning (meant for a node that starts
without a filled cache) is not given here.
"""

import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE = os.path.join(os.path.dirname(HERE), "manip_dynamics")
URDF = os.path.join(PACKAGE, "config", "puma560.urdf")


def every_kernel():
    """Call every library function that reaches a kernel, one state and a batch of 2."""
    from manip_dynamics import differential as dm
    from manip_dynamics import dynamics as dyn
    from manip_dynamics import kinematics as kin
    from manip_dynamics.model import Model

    with open(URDF) as f:
        model = Model.from_urdf(f.read(), tip_link="tool0")
    n, tip, base = model.n, model.tip_link, model.base_link
    for q in (np.full(n, 0.1), np.full((2, n), 0.1)):
        qd = np.full(q.shape, 0.2)
        kin.joint_transforms(model, q)
        kin.forward_kinematics(model, q)
        kin.pose_between(model, q, base, tip)
        for axes in (base, tip):
            kin.jacobian(model, q, tip, axes, point=[0.0, 0.0, 0.1])
            kin.jacobian_derivative(model, q, qd, tip, axes)
            kin.frame_state(model, q, tip, axes, qd=qd)
        kin.tip_state(model, q, qd)
        J = kin.jacobian(model, q, tip, base)
        kin.jacobian_measures(J)
        dyn.rnea(model, q, qd, qd, wrench=np.ones(6), wrench_frame=tip)
        dyn.mass_matrix(model, q)
        dyn.gravity_term(model, q)
        dyn.coriolis_matrix(model, q, qd)
        dyn.forward_dynamics(model, q, qd, qd)
        dyn.inverse_dynamics_terms(model, q, qd, qd, wrench=np.ones(6), wrench_frame=tip)
    J = kin.jacobian(model, np.full(n, 0.1), tip, base)
    kin.joint_rates(J, np.ones(6), damping=0.01)
    from manip_dynamics import trajectory
    trajectory.retime(model, np.stack([np.full(n, 0.1), np.full(n, 0.3)]), grid_points=10)
    T = kin.forward_kinematics(model, np.full(n, 0.1)).tip
    D = np.ones(6)
    dm.transform_motion_and_matrix(D, T)
    dm.transform_motion(D, T)
    dm.motion_transform(T)
    dm.delta_matrix(D)
    dm.relative_pose(T, T)


def node_paths():
    """Build the node's robot on the PUMA (runs every output and service once); needs rclpy."""
    try:
        from manip_dynamics.ros import parameters
        from manip_dynamics.ros.model_state import build_robot, say_if_compiling
    except ImportError as exc:  # no ROS in this environment: the library's kernels suffice
        print(f"fill_kernel_cache: node paths skipped ({exc})")
        return
    say_if_compiling(log=lambda text: None)  # said once per process: here, by main()
    with open(URDF) as f:
        values = dict(parameters.defaults(), tip_link="tool0")
        build_robot(f.read(), "parameter", values)


def main():
    """Compile every kernel into the cache unless it is filled already; return 0."""
    from manip_dynamics.kernels import cache

    started = time.monotonic()
    if cache.is_filled():
        return 0
    print(f"fill_kernel_cache: compiling the kernels into numba's cache (about "
          f"{cache.COMPILE_SECONDS} s, once per install or change of kernels/*.py; the node "
          f"then starts without compiling)", flush=True)
    cache.clear()
    # Two processes (two cores): the node's paths in a second one, the library's here. Both
    # may compile a kernel they share and each writes that kernel's cache index, so one may
    # drop the other's entry: a second pass here, after both, loads what is cached and
    # compiles what is missing (a few seconds), so the stamp is true.
    helper = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--node-paths"])
    try:
        every_kernel()
    finally:
        if helper.wait() != 0:
            raise SystemExit(f"fill_kernel_cache: the node paths' process failed "
                             f"(exit code {helper.returncode})")
    every_kernel()
    node_paths()
    cache.write_stamp()
    print(f"fill_kernel_cache: kernels compiled and cached in {time.monotonic() - started:.1f} s")
    return 0


if __name__ == "__main__":
    if sys.argv[1:] == ["--node-paths"]:  # main()'s second process
        node_paths()
        sys.exit(0)
    sys.exit(main())
