"""Build and install the manip_dynamics ament_python package."""

from glob import glob

from setuptools import setup

package_name = 'manip_dynamics'

# Parameter files and robot URDFs the package ships; config/ may be empty or absent.
config_files = sorted(glob('config/*.yaml') + glob('config/*.urdf'))

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
]
if config_files:
    data_files.append(('share/' + package_name + '/config', config_files))

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name, package_name + '.kernels', 'msg_adapters'],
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
    entry_points={
        'console_scripts': [
            'manip_dynamics_node = manip_dynamics.node:main',
        ],
    },
)
