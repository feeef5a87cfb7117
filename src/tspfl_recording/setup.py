"""Build script of the ament_python package tspfl_recording (colcon, or pip on the pip-only path)."""

from setuptools import find_packages, setup

package_name = 'tspfl_recording'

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
        'Recording and review of tspfl runs: the recorder node (rosbag2 MCAP), the bag writer and an independent bag reader, and the review tool that checks a recorded run and draws its figures.'
    ),
    license='Apache-2.0',
    entry_points={
        # Executables, installed to <prefix>/lib/tspfl_recording/<name> (setup.cfg) so that
        # 'ros2 run tspfl_recording <name>' finds them.
        'console_scripts': [
            'tspfl_record = tspfl_recording.recorder:main',
            'tspfl_review = tspfl_recording.review:main',
        ],
    },
)
