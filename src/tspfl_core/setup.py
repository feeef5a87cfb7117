"""Build script of the ament_python package tspfl_core (colcon, or pip on the pip-only path)."""

from setuptools import find_packages, setup

package_name = 'tspfl_core'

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
        'The ROS-free core of tspfl: the N-link pendulum model (Pinocchio), its closed-form and compiled dynamics, the plant integrator, task spaces, the task-space PFL law and tracking, goal levels, balancing (LQR) and swing-up metrics. Imported by the simulator, the planner and the controller; no rclpy.'
    ),
    license='Apache-2.0',
)
