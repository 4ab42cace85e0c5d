"""manip_dynamics: kinematics and dynamics of a serial arm from its URDF, in numpy.

Modules: :mod:`.model` (the fixed chain, built once), :mod:`.kinematics`,
:mod:`.differential`, :mod:`.dynamics`, :mod:`.lagrange` (the notes' reference),
:mod:`.kernels` (the compiled per-state algorithms). The ROS 2 side imports rclpy
and messages, nothing else here does: :mod:`.ros` (the node) and
:mod:`.msg_adapters` (messages <-> numpy).
"""

import importlib.util as _util
import os as _os
import sys as _sys


def _msg_adapters_beside() -> None:
    """Import manip_dynamics.msg_adapters from beside this folder when run from the source.

    The folder msg_adapters/ sits next to this one in the source tree; setup.py installs it
    as manip_dynamics.msg_adapters (package_dir), so a plain install has it inside this
    folder. Imported from the source tree (the tests; colcon --symlink-install, which links
    only top-level packages into its build directory and ignores a subpackage's
    package_dir), it is not: load it from beside, once, by that name.
    """
    here = _os.path.dirname(_os.path.realpath(__file__))
    beside = _os.path.join(_os.path.dirname(here), "msg_adapters")
    name = __name__ + ".msg_adapters"
    if (_os.path.isdir(_os.path.join(here, "msg_adapters")) or name in _sys.modules
            or not _os.path.isfile(_os.path.join(beside, "__init__.py"))):
        return
    spec = _util.spec_from_file_location(name, _os.path.join(beside, "__init__.py"),
                                         submodule_search_locations=[beside])
    assert spec is not None and spec.loader is not None  # a file that exists: a source loader
    module = _util.module_from_spec(spec)
    _sys.modules[name] = module
    spec.loader.exec_module(module)
    globals()["msg_adapters"] = module


_msg_adapters_beside()
