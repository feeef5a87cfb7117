"""The packages' layers, as docs/design.md draws them: the core imports no
ROS and no other tspfl package, no node package imports another, and the
tools sit on top.

Each package's modules are imported in a fresh interpreter and the
packages that came with them are listed (what an import pulls in, not what
a file names).
"""

import json
import subprocess
import sys

import pytest

#: package -> the tspfl packages (and rclpy) it may bring in
ALLOWED = {
    'tspfl_core': set(),
    'tspfl_ros': {'rclpy', 'tspfl_msgs', 'tspfl_core'},
    'tspfl_sim': {'rclpy', 'tspfl_msgs', 'tspfl_core', 'tspfl_ros'},
    'tspfl_planner': {'rclpy', 'tspfl_msgs', 'tspfl_core', 'tspfl_ros'},
    'tspfl_controller': {'rclpy', 'tspfl_msgs', 'tspfl_core', 'tspfl_ros'},
    'tspfl_recording': {'rclpy', 'tspfl_msgs', 'tspfl_core', 'tspfl_ros'},
}
WATCHED = {'rclpy', 'tspfl_msgs', 'tspfl_core', 'tspfl_ros', 'tspfl_sim',
           'tspfl_planner', 'tspfl_controller', 'tspfl_recording',
           'tspfl_bringup'}

PROBE = '''
import importlib, json, pkgutil, sys
pkg = importlib.import_module(sys.argv[1])
for info in pkgutil.walk_packages(pkg.__path__, sys.argv[1] + '.'):
    importlib.import_module(info.name)
print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))
'''


@pytest.mark.parametrize('package', sorted(ALLOWED))
def test_a_package_brings_in_only_the_layers_below_it(package):
    out = subprocess.run([sys.executable, '-c', PROBE, package], check=True,
                         capture_output=True, text=True).stdout
    loaded = set(json.loads(out.strip().splitlines()[-1])) & WATCHED
    assert loaded - {package} <= ALLOWED[package], (
        f'{package} brings in {sorted(loaded - {package} - ALLOWED[package])}')
