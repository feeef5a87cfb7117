"""Build script of the ament_python package tspfl_planner (colcon, or pip on the pip-only path)."""

from setuptools import find_packages, setup

package_name = 'tspfl_planner'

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
        "Swing-up planning: the paper's pruned task-space search (Shkolnik and Tedrake, Algorithms 1 and 2), the trajectory optimization that refines a plan to the upright at rest, verification and feedback design; the planner node (service and action) and its client."
    ),
    license='Apache-2.0',
    entry_points={
        # Node executables, installed to <prefix>/lib/tspfl_planner/<name> (setup.cfg) so that
        # 'ros2 run tspfl_planner <name>' finds them.
        'console_scripts': [
            'planner_node = tspfl_planner.planner_node:main',
            'plan_client = tspfl_planner.plan_client:main',
        ],
    },
)
