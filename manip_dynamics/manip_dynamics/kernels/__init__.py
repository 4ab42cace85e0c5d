"""Compiled kernels: the per-state algorithms of kinematics and dynamics, each written once.

Each algorithm is one function over ONE state, in plain scalar loops the way a textbook
writes it, compiled by numba; a batch of N states runs that same function in a loop inside
compiled code (the ``*_batch`` drivers), so (n,) and (N, n) share one implementation.

By algorithm, each file opening with the formulas it implements:

* :mod:`.kinematics` — forward kinematics, Jacobians (any point, any axes), J̇, and a
  frame's pose, Jacobians, measures and twists from one call (:func:`frame_batch`);
* :mod:`.rnea` — inverse dynamics by recursive Newton–Euler, gravity torques;
* :mod:`.crba` — mass matrix (composite rigid body), Coriolis matrix, the split dynamics;
* :mod:`.svd` — singular values (one-sided Jacobi), manipulability and condition number,
  damped least squares, the task-space inertia Λ;
* :mod:`.limits` — joint-limit ratios along a trajectory and its slowest-safe time scale;
* :mod:`.retiming` — time-optimal path timing: controllable sets and the fastest profile;
* :mod:`.differential` — relative poses, the 6x6 motion transform, Δ;
* :mod:`.common` — the model's structures (:class:`Chain`, :class:`BodyInertia`), the
  per-model :class:`Workspace`, 3-vector helpers.

The kernels take ``(model, workspace, ...)``: ``Model.kernel_model`` (the chain, the inertias
and the frames in one array, :func:`.common.pack_model`) and ``Model.workspace``; frames by
their index (``Model.frame_index``). Nothing here checks its arguments' shapes:
:mod:`..kinematics` and :mod:`..dynamics` validate them with :mod:`..checks` and pass
C-contiguous float64 arrays (int and bool for the indices and masks); the kernels of one
state or a batch check that the joint values are finite, and say so in their result (the
entry points then raise, naming the value). Every result goes into an output array the
caller allocated (fresh per call), so one
Model can serve several threads (kernels hold the GIL; the workspace lives within one call).
The first call of each kernel after a change of its file compiles it (seconds); the machine
code is cached on disk (see :mod:`.common`).
"""

from .common import (BodyInertia, Chain, Entry, Frames, Workspace, pack_model, with_inertia,
                     workspace_size)
from .crba import coriolis_matrix_batch, dynamics_terms_batch, mass_matrix_batch
from .differential import (delta_matrix_batch, motion_transform_batch, relative_pose_batch,
                           transform_motion_batch)
from .kinematics import (forward_kinematics_batch, frame_batch, jacobian_batch,
                         jacobian_batch_from_poses, jacobian_derivative_batch,
                         joint_transforms_batch)
from .limits import limit_ratios_batch, time_scale_batch
from .retiming import controllable_sets, fastest_profile
from .rnea import gravity_torques_batch, rnea_batch
from .svd import (damped_least_squares, jacobian_measures_batch, singular_values,
                  task_inertia)

__all__ = [
    "BodyInertia", "Chain", "Entry", "Frames", "Workspace", "pack_model", "with_inertia",
    "workspace_size",
    "coriolis_matrix_batch", "dynamics_terms_batch", "mass_matrix_batch",
    "delta_matrix_batch", "motion_transform_batch", "relative_pose_batch",
    "transform_motion_batch",
    "forward_kinematics_batch", "frame_batch", "jacobian_batch", "jacobian_batch_from_poses",
    "jacobian_derivative_batch", "joint_transforms_batch",
    "gravity_torques_batch", "rnea_batch",
    "damped_least_squares", "jacobian_measures_batch", "singular_values", "task_inertia",
    "limit_ratios_batch", "time_scale_batch",
    "controllable_sets", "fastest_profile",
]
