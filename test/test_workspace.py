"""The workspace as a user meets it: ament index, executables, imports, setup, activation."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, VENV, sourced_env

SRC = REPO / 'src'
sys.path.insert(0, str(REPO / 'tools'))
from setup_helpers import source_packages  # noqa: E402

PACKAGES = source_packages()
PACKAGE_NAMES = [name for name, _, _ in PACKAGES]
PYTHON_PACKAGES = [(name, path) for name, build_type, path in PACKAGES if build_type == 'ament_python']


def _clean_env() -> dict:
    """A shell that has not entered the venv (no VIRTUAL_ENV, PYTHONPATH, AMENT_PREFIX_PATH)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('VIRTUAL_ENV', 'PYTHONPATH', 'AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH',
                        'LD_LIBRARY_PATH', '_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'PYTHONHOME',
                        'COLCON_PREFIX_PATH')}
    env['PATH'] = os.pathsep.join(p for p in env.get('PATH', '').split(os.pathsep)
                                  if not p.startswith(str(VENV)))
    return env


def declared_console_scripts() -> list[tuple[str, str]]:
    """(package, executable) for every console_scripts entry point in the packages' setup.py.

    Read from the sources the way colcon reads them (setup.py run up to its
    configuration), not from what was built.
    """
    code = ('import json; from distutils.core import run_setup; '
            'd = run_setup("setup.py", script_args=["--dry-run"], stop_after="config"); '
            'print(json.dumps((d.entry_points or {}).get("console_scripts", [])))')
    declared = []
    for name, path in PYTHON_PACKAGES:
        out = subprocess.run([sys.executable, '-c', code], cwd=path, check=True,
                             capture_output=True, text=True, timeout=60).stdout
        for spec in json.loads(out.strip().splitlines()[-1]):
            declared.append((name, spec.split('=', 1)[0].strip()))
    return declared


def pytest_generate_tests(metafunc):
    if 'console_script' in metafunc.fixturenames:
        scripts = declared_console_scripts()
        metafunc.parametrize('console_script', scripts, ids=[f'{p}/{e}' for p, e in scripts])


def test_layout():
    assert set(PACKAGE_NAMES) >= {'tspfl_msgs', 'tspfl_sim', 'tspfl_controller', 'tspfl_planner'}
    for name, build_type, path in PACKAGES:
        assert (path / 'package.xml').is_file()
        if build_type == 'ament_python':
            assert (path / 'setup.py').is_file() and (path / 'setup.cfg').is_file()
            assert (path / 'resource' / name).is_file()
            assert (path / name / '__init__.py').is_file()
            cfg = (path / 'setup.cfg').read_text()
            assert f'script_dir=$base/lib/{name}' in cfg and f'install_scripts=$base/lib/{name}' in cfg


@pytest.mark.parametrize('package', PACKAGE_NAMES)
def test_ament_index_finds_package(package):
    """What `ros2 run` and `ros2 pkg prefix` do: look the package up in the ament index."""
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    assert os.path.realpath(get_package_prefix(package)) == os.path.realpath(VENV)
    share = Path(get_package_share_directory(package))
    assert (share / 'package.xml').is_file()


def test_declared_executables_match_the_build():
    """The installed metadata declares the same console scripts as the sources (no stale build)."""
    from importlib.metadata import distribution
    built = []
    for name, _ in PYTHON_PACKAGES:
        for ep in distribution(name).entry_points:
            if ep.group == 'console_scripts':
                built.append((name, ep.name))
    assert sorted(built) == sorted(declared_console_scripts())


def test_executable_is_where_ros2_run_looks(console_script):
    """ros2 run <pkg> <exe> runs <prefix>/lib/<pkg>/<exe>, found through the ament index."""
    from ament_index_python.packages import get_package_prefix
    package, executable = console_script
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    assert path.is_file(), f'{path} is missing: declared in {package}/setup.py but not installed'
    assert os.access(path, os.X_OK), f'{path} is not executable'
    # the pip-only path: the same executable on PATH of the entered environment
    on_path = VENV / 'bin' / executable
    assert on_path.exists() and on_path.resolve() == path.resolve()


def test_python_packages_import_from_plain_venv_python():
    """No PYTHONPATH, no activation: the venv's python imports the (symlink-installed) sources."""
    code = ('import importlib, json, sys; '
            'print(json.dumps({n: importlib.import_module(n).__file__ for n in sys.argv[1:]}))')
    names = [name for name, _ in PYTHON_PACKAGES]
    out = subprocess.run([str(VENV / 'bin' / 'python'), '-c', code, *names], env=_clean_env(),
                         check=True, capture_output=True, text=True, timeout=60).stdout
    files = json.loads(out.strip().splitlines()[-1])
    for name, path in PYTHON_PACKAGES:
        # symlink install: the module is the file in src/, edits take effect without rebuilding
        assert Path(files[name]).resolve() == (path / name / '__init__.py').resolve()


def test_config_files_are_installed():
    from ament_index_python.packages import get_package_share_directory
    share = Path(get_package_share_directory('tspfl_bringup')) / 'config'
    for yaml_file in sorted((REPO / 'config').glob('*.yaml')):
        installed = share / yaml_file.name
        assert installed.is_file(), f'{yaml_file.name} not installed (run make setup)'
        assert installed.read_bytes() == yaml_file.read_bytes()


def test_activation_file():
    """`source .venv/bin/activate` alone enters the whole environment."""
    clean = _clean_env()
    env = sourced_env(clean)
    assert Path(env['VIRTUAL_ENV']).resolve() == VENV.resolve()
    assert env['AMENT_PREFIX_PATH'].split(':')[0] == str(VENV)
    assert env['CMAKE_PREFIX_PATH'].split(':')[0] == str(VENV)
    assert env['NUMBA_CACHE_DIR'].startswith(str(VENV / 'numba_cache') + '/')
    again = sourced_env(env)  # entering twice adds nothing twice
    assert again['AMENT_PREFIX_PATH'] == env['AMENT_PREFIX_PATH']
    assert again['CMAKE_PREFIX_PATH'] == env['CMAKE_PREFIX_PATH']
    code = ('import sys; from ament_index_python.packages import get_package_prefix; '
            'print(" ".join(get_package_prefix(p) for p in sys.argv[1:]))')
    out = subprocess.run(['python', '-c', code, *PACKAGE_NAMES], env=env, check=True,
                         capture_output=True, text=True, timeout=60).stdout
    assert set(out.split()) == {str(VENV)}
    # an executable from PATH, found the way ros2 run finds it
    help_text = subprocess.run(['plan_client', '--help'], env=env, check=True,
                               capture_output=True, text=True, timeout=120).stdout
    assert 'plan_swing_up' in help_text
    # setup_env.sh gives the same environment
    compat = sourced_env(clean, REPO / 'setup_env.sh')
    for key in ('VIRTUAL_ENV', 'AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'NUMBA_CACHE_DIR'):
        assert compat[key] == env[key], key


def test_deactivate_undoes_the_environment():
    script = (f'source {VENV / "bin" / "activate"} >/dev/null && deactivate && '
              'echo "A=${AMENT_PREFIX_PATH-unset} C=${CMAKE_PREFIX_PATH-unset} '
              'N=${NUMBA_CACHE_DIR-unset} V=${VIRTUAL_ENV-unset}"')
    env = dict(_clean_env(), AMENT_PREFIX_PATH='/opt/other')
    out = subprocess.run(['bash', '-c', script], env=env, check=True, capture_output=True,
                         text=True, timeout=30).stdout.strip()
    assert out == 'A=/opt/other C=unset N=unset V=unset'


def test_activate_block_is_written_once():
    from setup_helpers import ACTIVATE_BEGIN, DEACTIVATE_HOOK, activate_text
    text = (VENV / 'bin' / 'activate').read_text()
    assert text.count(ACTIVATE_BEGIN) == 1 and text.count(DEACTIVATE_HOOK) == 1
    assert activate_text(text, str(VENV), str(REPO)) == text


def _installed_state() -> dict:
    """mtime and size of everything setup installs or records for the project's packages."""
    roots = [VENV / '.tspfl', VENV / 'colcon' / 'build']
    roots += [VENV / 'share' / name for name in PACKAGE_NAMES]
    roots += [VENV / 'lib' / name for name in PACKAGE_NAMES]
    roots += [VENV / 'lib' / 'python3.11' / 'site-packages' / 'tspfl_msgs']
    files = list(VENV.glob('lib/libtspfl_*')) + list(VENV.glob('lib/python3.11/site-packages/*.pth'))
    state = {}
    for root in roots:
        if root.exists():
            files += [p for p in root.rglob('*') if '__pycache__' not in p.parts]
    for path in files:
        st = path.lstat()
        state[str(path)] = (st.st_mtime_ns, st.st_size)
    return state


def _run_setup(timeout: float) -> tuple[subprocess.CompletedProcess, float]:
    start = time.monotonic()
    result = subprocess.run([str(REPO / 'tools' / 'setup.sh')], cwd=REPO, env=_clean_env(),
                            capture_output=True, text=True, timeout=timeout)
    return result, time.monotonic() - start


@pytest.mark.slow
def test_setup_second_run_does_nothing():
    # the first run brings everything up to date (normally a no-op: make test ran setup already)
    first, _ = _run_setup(timeout=1200)
    assert first.returncode == 0, first.stdout + first.stderr
    before = _installed_state()
    second, _ = _run_setup(timeout=300)
    assert second.returncode == 0, second.stdout + second.stderr
    out = second.stdout
    assert 'up to date (requirements.txt and constraints.txt unchanged)' in out, out
    assert 'nothing to repair' in out, out
    assert 'nothing to rebuild' in out, out
    assert 'up to date (numba sources unchanged)' in out, out
    assert 'building:' not in out and 'Starting >>>' not in out, out
    assert _installed_state() == before, 'the second setup run touched installed files'
