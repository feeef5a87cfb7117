"""Build script of the ament_python package tspfl_controller (colcon, or pip on the pip-only path)."""

from setuptools import find_packages, setup

package_name = 'tspfl_controller'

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
        'The controller node: tracks a swing-up plan with the task-space PFL law or its joint-torque feedback, then balances at the upright; its supervision (re-planning, rank watch).'
    ),
    license='Apache-2.0',
    entry_points={
        # Node executables, installed to <prefix>/lib/tspfl_controller/<name> (setup.cfg) so that
        # 'ros2 run tspfl_controller <name>' finds them.
        'console_scripts': [
            'controller_node = tspfl_controller.controller_node:main',
        ],
    },
)
