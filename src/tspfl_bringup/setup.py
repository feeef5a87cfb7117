"""Build script of the ament_python package tspfl_bringup.

The robot parameter files live in the repository's top-level config/
directory; src/tspfl_bringup/config is a symlink to it, so that they are
installed from here to share/tspfl_bringup/config (data_files is the only way
they get installed).
"""

from glob import glob

from setuptools import find_packages, setup

package_name = 'tspfl_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        # The ament index marker: how ros2 run and ament_index_python find the package.
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='tspfl maintainers',
    maintainer_email='tspfl-maintainers@example.org',
    description='Parameter files for every tspfl robot (installed to share/tspfl_bringup/config) and the one-command bringup that starts the simulator, planner, controller and recorder as processes and summarizes the run.',
    license='Apache-2.0',
    entry_points={
        # Executables, installed to <prefix>/lib/tspfl_bringup/<name> (setup.cfg).
        'console_scripts': [
            'tspfl_bringup = tspfl_bringup.bringup:main',
        ],
    },
)
