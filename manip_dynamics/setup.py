"""Build and install the manip_dynamics ament_python package."""

import os
from glob import glob

from setuptools import setup

package_name = 'manip_dynamics'

# Parameter files and robot URDFs the package ships; config/ may be empty or absent.
config_files = sorted(glob('config/*.yaml') + glob('config/*.urdf') + glob('config/*.xacro'))

# msg_adapters/ sits beside manip_dynamics/ in the source tree and is installed as
# manip_dynamics.msg_adapters. colcon --symlink-install runs this file (a link) from its build
# directory, where it links only top-level packages: the folder is named from the source
# directory, relative to where this runs. There the package is not linked into manip_dynamics/
# either: manip_dynamics/__init__.py imports it from beside.
msg_adapters = os.path.relpath(
    os.path.join(os.path.dirname(os.path.realpath(__file__)), 'msg_adapters'))

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
]
if config_files:
    data_files.append(('share/' + package_name + '/config', config_files))
# The executable: a plain script (bin/manip_dynamics_node) rather than a console_scripts entry
# point, so that its first lines, not setuptools' wrapper, run first (see the script).
data_files.append(('lib/' + package_name, ['bin/manip_dynamics_node']))

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name, package_name + '.kernels', package_name + '.ros',
              package_name + '.msg_adapters'],
    package_dir={package_name + '.msg_adapters': msg_adapters},
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='manip_dynamics maintainers',
    maintainer_email='maintainers@users.noreply.manipdynamics.example',
    description=(
        'ROS 2 node: kinematics, Jacobians, differential motion and inverse dynamics '
        'of a robot arm from its URDF and joint_states'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
)
