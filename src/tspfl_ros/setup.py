"""Build script of the ament_python package tspfl_ros (colcon, or pip on the pip-only path)."""

from setuptools import find_packages, setup

package_name = 'tspfl_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        # The ament index marker: how ros2 run and ament_index_python find the package.
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='tspfl maintainers',
    maintainer_email='tspfl-maintainers@example.org',
    description=(
        "The ROS plumbing every tspfl node shares: QoS profiles, time stamps, the spin loop, the JointState CDR fast path, robot and node parameters, and the conversion between tspfl_msgs and the core's types."
    ),
    license='Apache-2.0',
)
