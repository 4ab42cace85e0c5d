"""The node's ~/markers: manipulability ellipsoids (and the estimated force) for RViz.

:func:`markers` fills one visualization_msgs/MarkerArray of a joint state, frame_id =
base_link, stamped with the joint state's stamp, every marker at the tip origin:

* ns ``velocity_ellipsoid`` (id 0), a SPHERE: the tip's velocity manipulability ellipsoid
  {J_v q̇ : |q̇| <= 1} of the linear rows J_v (base axes) of the tip Jacobian. Its
  orientation is the rotation whose columns are J_v's left singular vectors (the principal
  axes, det +1), so the marker's x, y, z axes are those vectors; RViz's SPHERE scale is the
  full diameter along each axis, so scale = 2 σ_i · ``marker_scale`` [m per m/s]: with
  the default 1, the ellipsoid's semi-axes are the tip speeds [m/s] a unit joint-rate
  vector gives along them, drawn as metres.
* ns ``force_ellipsoid`` (id 0), a SPHERE on the same axes: the force ellipsoid
  {F : |J_vᵀ F| <= 1}, semi-axes 1/σ_i [N per unit joint effort], scale = 2 (1/σ_i) ·
  ``force_marker_scale`` [m per N]; near a singularity 1/σ_i is capped at
  ``FORCE_CAP_RATIO`` / σ_max (see :func:`manipulability_ellipsoids`), so it stays drawable.
* ns ``external_force`` (id 0), an ARROW from the tip origin along the estimated external
  force F [N] (base axes: the environment's force on the tip, from the estimator's external
  joint torques r by :func:`~manip_dynamics.observer.external_wrench`), length |F| ·
  ``force_marker_scale``; only while the estimator runs (otherwise action DELETE).

Each marker has action ADD and a lifetime of ``LIFETIME`` s, so the picture disappears
when the node stops publishing. The node publishes at most ``MAX_RATE`` Hz and only while
someone subscribes.
"""

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from .. import kinematics as kin
from ..observer import external_wrench
from ..rotations import quaternion_from_matrix
from ..task_space import manipulability_ellipsoids

MAX_RATE = 30.0        # Hz: markers are computed at most this often
LIFETIME = 0.5         # s: a marker not refreshed for this long disappears
FORCE_CAP_RATIO = 20.0  # force semi-axes at most this many times 1/σ_max
NAMESPACES = ("velocity_ellipsoid", "force_ellipsoid", "external_force")
COLORS = {"velocity_ellipsoid": (0.1, 0.4, 1.0, 0.45), "force_ellipsoid": (1.0, 0.5, 0.1, 0.3),
          "external_force": (1.0, 0.0, 0.0, 0.9)}


def make_markers(model):
    """Return the reusable MarkerArray of ``model``: frames, namespaces, colors filled."""
    array = MarkerArray()
    for ns in NAMESPACES:
        marker = Marker(ns=ns, id=0, action=Marker.ADD,
                        type=Marker.ARROW if ns == "external_force" else Marker.SPHERE,
                        lifetime=Duration(sec=int(LIFETIME), nanosec=int(LIFETIME % 1 * 1e9)))
        marker.header.frame_id = model.base_link
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = COLORS[ns]
        marker.pose.orientation.w = 1.0
        array.markers.append(marker)
    return array


def _sphere(marker, position, rotation, diameters):
    p = marker.pose.position
    p.x, p.y, p.z = position
    o = marker.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_matrix(rotation).tolist()
    s = marker.scale
    s.x, s.y, s.z = diameters


def markers(array, robot, q, stamp, external_torques=None):
    """Fill ``array`` (from :func:`make_markers`) for positions q (n,); return it, or None.

    ``external_torques`` r (n,) [N·m or N] the estimator's, or None (no arrow). None is
    returned if a result is not finite (nothing to draw).
    """
    model = robot.model
    tip = kin.tip_state(model, q)
    position, J_v = tip.pose[:3, 3], tip.jacobian_base[:3]
    if not (np.isfinite(position).all() and np.isfinite(J_v).all()):
        return None
    ellipsoids = manipulability_ellipsoids(J_v, FORCE_CAP_RATIO)
    velocity, force_ellipsoid, arrow = array.markers
    scale, force_scale = robot.parameters["marker_scale"], robot.parameters["force_marker_scale"]
    origin = position.tolist()
    _sphere(velocity, origin, ellipsoids.rotation,
            (2.0 * scale * ellipsoids.velocity_lengths).tolist())
    _sphere(force_ellipsoid, origin, ellipsoids.rotation,
            (2.0 * force_scale * ellipsoids.force_lengths).tolist())
    force = None
    if external_torques is not None:
        force = external_wrench(tip.jacobian_base, external_torques)[:3]
    if force is None or not np.isfinite(force).all():
        arrow.action = Marker.DELETE
    else:
        arrow.action = Marker.ADD
        end = (position + force_scale * np.asarray(force, dtype=float)).tolist()
        arrow.points = [Point(x=origin[0], y=origin[1], z=origin[2]),
                        Point(x=end[0], y=end[1], z=end[2])]
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.02, 0.04, 0.06  # shaft, head, head
    for marker in array.markers:
        marker.header.stamp = stamp
    return array
