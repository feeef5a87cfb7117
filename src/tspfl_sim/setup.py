"""Build script of the ament_python package tspfl_sim (colcon, or pip on the pip-only path)."""

from setuptools import find_packages, setup

package_name = 'tspfl_sim'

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
        'The simulator node: steps the core plant (tspfl_core) in lockstep with the controller or in real time, and publishes its joint states, clock and markers.'
    ),
    license='Apache-2.0',
    entry_points={
        # Node executables, installed to <prefix>/lib/tspfl_sim/<name> (setup.cfg) so that
        # 'ros2 run tspfl_sim <name>' finds them.
        'console_scripts': [
            'sim_node = tspfl_sim.sim_node:main',
        ],
    },
)
