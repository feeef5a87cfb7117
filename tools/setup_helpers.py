"""Steps of tools/setup.sh that are easier in Python than in bash.

Usage: python tools/setup_helpers.py COMMAND ARGS...

  check-lock CONSTRAINTS        stdin is `pip freeze`; fail if a package is not locked
  fix-cmake VENV                rewrite the wheels' build-machine paths in VENV/share/**/*.cmake
  changed-packages VENV STAMP KEY
                                print the src/ packages whose build inputs changed
  record-packages VENV STAMP KEY PKG...
                                record PKG... as built (after colcon succeeded)
  link VENV                     .pth for symlink-installed packages, executables in VENV/bin
  activate VENV ROOT            add the tspfl environment block to VENV/bin/activate
  smoke VENV                    import every interface and package, look each up in the ament index

Runs with the venv's interpreter; imports nothing from ROS at module level.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
import sysconfig
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'src'

# Paths of the machine that built the ROS wheels, found in their CMake configs.
WHEEL_PYTHON_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
WHEEL_NUMPY_INCLUDE = '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'


def _normalize(name: str) -> str:
    return re.sub(r'[-_.]+', '-', name).lower()


def source_packages() -> list[tuple[str, str, Path]]:
    """(name, build_type, path) of every package under src/, as colcon finds them."""
    found = []
    for dirpath, dirnames, filenames in os.walk(SRC, followlinks=False):
        if 'COLCON_IGNORE' in filenames:
            dirnames[:] = []
            continue
        if 'package.xml' in filenames:
            root = ET.parse(Path(dirpath) / 'package.xml').getroot()
            name = root.findtext('name').strip()
            build_type = (root.findtext('export/build_type') or 'ament_cmake').strip()
            found.append((name, build_type, Path(dirpath)))
            dirnames[:] = []
        dirnames[:] = [d for d in dirnames if not d.startswith('.') and d != '__pycache__']
    return sorted(found)


def cmd_check_lock(constraints: str) -> int:
    locked = {}
    for line in Path(constraints).read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if '==' in line:
            name, version = line.split('==', 1)
            locked[_normalize(name)] = version.strip()
    own = {_normalize(name) for name, _, _ in source_packages()}
    problems = []
    for line in sys.stdin.read().splitlines():
        line = line.strip()
        if not line or line.startswith('#') or line.startswith('-e') or '==' not in line:
            continue
        name, version = line.split('==', 1)
        key = _normalize(name)
        if key in own:
            continue
        if locked.get(key) != version:
            problems.append(f'{name}=={version} (lock: {locked.get(key, "absent")})')
    if problems:
        print('ERROR: installed packages that constraints.txt does not lock:', file=sys.stderr)
        for p in problems:
            print('    ' + p, file=sys.stderr)
        print('Regenerate the lock after changing requirements.txt:\n'
              '    .venv/bin/pip freeze --exclude-editable | grep -v "^tspfl" > constraints.txt',
              file=sys.stderr)
        return 1
    return 0


def cmd_fix_cmake(venv: str) -> int:
    share = Path(venv) / 'share'
    replacements = None
    fixed = 0
    for path in share.rglob('*.cmake'):
        text = path.read_text(errors='surrogateescape')
        if '/opt/python/cp311-cp311' not in text:
            continue
        if replacements is None:
            import numpy  # only when something needs fixing
            py_include = sysconfig.get_paths()['include']
            replacements = [(WHEEL_NUMPY_INCLUDE, numpy.get_include()),
                            (WHEEL_PYTHON_INCLUDE, py_include)]
            for _, new in replacements:
                if not Path(new).is_dir():
                    print(f'ERROR: include directory {new} does not exist', file=sys.stderr)
                    return 1
        for old, new in replacements:
            text = text.replace(old, new)
        if '/opt/python/cp311-cp311' in text:
            print(f'ERROR: {path} names a build-machine path this script does not know:',
                  file=sys.stderr)
            print('    ' + next(l for l in text.splitlines() if '/opt/python/cp311' in l),
                  file=sys.stderr)
            return 1
        path.write_text(text, errors='surrogateescape')
        fixed += 1
    print(f'    {fixed} file(s) repaired' if fixed else '    nothing to repair')
    return 0


def _package_hash(build_type: str, path: Path, key: str) -> str:
    """Hash of what a build of this package depends on.

    ament_python packages are symlink-installed, so their Python modules are
    used in place: only setup.py, setup.cfg, package.xml, resource/ and data
    files (e.g. config/ through its symlink) need a rebuild when they change.
    Other packages (tspfl_msgs) hash every file.
    """
    digest = hashlib.sha256(f'{key}\n{build_type}\n'.encode())
    files = []
    for dirpath, dirnames, filenames in os.walk(path, followlinks=True):
        dirnames[:] = sorted(d for d in dirnames
                             if d != '__pycache__' and not d.startswith('.')
                             and not d.endswith('.egg-info'))
        for f in filenames:
            rel = (Path(dirpath) / f).relative_to(path)
            if f.endswith('.pyc'):
                continue
            if build_type == 'ament_python' and f.endswith('.py') and str(rel) != 'setup.py':
                continue
            files.append(rel)
    for rel in sorted(files):
        digest.update(f'{rel}\n'.encode())
        digest.update(hashlib.sha256((path / rel).read_bytes()).digest())
    return digest.hexdigest()


def cmd_changed_packages(venv: str, stamp: str, key: str) -> int:
    try:
        recorded = json.loads(Path(stamp).read_text())
    except (OSError, ValueError):
        recorded = {}
    current = {}
    changed = []
    for name, build_type, path in source_packages():
        current[name] = _package_hash(build_type, path, key)
        entry = recorded.get(name)
        if not isinstance(entry, dict) or entry.get('hash') != current[name]:
            changed.append(name)
        elif not all((Path(venv) / rel).exists() for rel in entry.get('installed', [])):
            changed.append(name)  # something that was installed has been removed since
    _write_if_changed(Path(stamp + '.pending'), json.dumps(current, indent=1, sort_keys=True))
    print(' '.join(changed))
    return 0


def _installed_files(venv: str, name: str) -> list[str]:
    """Paths (relative to the prefix) whose absence means the package must be rebuilt."""
    prefix = Path(venv)
    files = [prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / name,
             prefix / 'share' / name / 'package.xml']
    lib_dir = prefix / 'lib' / name  # executables of ament_python packages
    if lib_dir.is_dir():
        files += sorted(p for p in lib_dir.iterdir() if p.is_file())
    return [str(p.relative_to(prefix)) for p in files if p.exists()]


def cmd_record_packages(venv: str, stamp: str, key: str, *names: str) -> int:
    try:
        recorded = json.loads(Path(stamp).read_text())
    except (OSError, ValueError):
        recorded = {}
    pending = json.loads(Path(stamp + '.pending').read_text())
    for name in names:
        recorded[name] = {'hash': pending[name], 'installed': _installed_files(venv, name)}
    Path(stamp).write_text(json.dumps(recorded, indent=1, sort_keys=True))
    return 0


def _write_if_changed(path: Path, text: str) -> bool:
    if path.exists() and path.read_text() == text:
        return False
    path.write_text(text)
    return True


def cmd_link(venv: str) -> int:
    venv_path = Path(venv)
    packages = source_packages()
    # 1. colcon's `setup.py develop --editable` writes no .pth file: the
    #    packages are importable only through PYTHONPATH hooks. A .pth file
    #    makes them importable from the venv's plain python, pytest and scripts.
    #    colcon lists those hooks in share/<pkg>/package.dsv (the develop hook
    #    itself lives in the build directory).
    develop_paths = []
    for name, _, _ in packages:
        package_dsv = venv_path / 'share' / name / 'package.dsv'
        if not package_dsv.exists():
            continue
        for entry in package_dsv.read_text().splitlines():
            kind, _, rel = entry.partition(';')
            if kind != 'source' or not rel.endswith('pythonpath_develop.dsv'):
                continue
            hook = venv_path / rel
            for line in hook.read_text().splitlines():
                parts = line.split(';')
                if len(parts) == 3 and parts[1] == 'PYTHONPATH':
                    path = Path(parts[2]) if os.path.isabs(parts[2]) else venv_path / parts[2]
                    develop_paths.append(str(path))
    site = Path(sysconfig.get_paths(vars={'base': venv, 'platbase': venv})['purelib'])
    pth = site / 'tspfl_develop.pth'
    text = ''.join(p + '\n' for p in develop_paths)
    changed = _write_if_changed(pth, text)
    print(f'    {pth.name}: {len(develop_paths)} package path(s)'
          + (' (updated)' if changed else ' (unchanged)'))

    # 2. Executables live in <prefix>/lib/<pkg>/ (for ros2 run); the pip-only
    #    path gets them on PATH as symlinks in <venv>/bin.
    bin_dir = venv_path / 'bin'
    own_dirs = {str(venv_path / 'lib' / name) for name, bt, _ in packages if bt == 'ament_python'}
    for entry in bin_dir.iterdir():
        if entry.is_symlink():
            target = os.path.normpath(os.path.join(bin_dir, os.readlink(entry)))
            if os.path.dirname(target) in own_dirs and not os.path.exists(target):
                entry.unlink()
                print(f'    removed stale {entry.name}')
    linked = 0
    for name, build_type, _ in packages:
        lib_dir = venv_path / 'lib' / name
        if build_type != 'ament_python' or not lib_dir.is_dir():
            continue
        for exe in sorted(lib_dir.iterdir()):
            if not (exe.is_file() and os.access(exe, os.X_OK)):
                continue
            link = bin_dir / exe.name
            rel = os.path.relpath(exe, bin_dir)
            if link.is_symlink() and os.readlink(link) == rel:
                linked += 1
                continue
            if link.exists() or link.is_symlink():
                print(f'    WARNING: {link} exists and is not ours; {exe} not linked', file=sys.stderr)
                continue
            link.symlink_to(rel)
            linked += 1
            print(f'    linked {link.name} -> {rel}')
    print(f'    {linked} executable(s) on PATH in {bin_dir}')
    return 0


# The block appended to <venv>/bin/activate (bash and zsh), between these
# markers; rewritten in place by every setup run, so it is there once.
ACTIVATE_BEGIN = '# >>> tspfl environment (written by tools/setup.sh, do not edit) >>>'
ACTIVATE_END = '# <<< tspfl environment <<<'
#: the line put first in deactivate(): it undoes the block
DEACTIVATE_HOOK = ('    if command -v _tspfl_deactivate >/dev/null 2>&1; then '
                   '_tspfl_deactivate; fi  # tspfl')

ACTIVATE_BLOCK = r"""{begin}
# AMENT_PREFIX_PATH: how ament_index_python (and `ros2 run`) find the
# packages and their executables; CMAKE_PREFIX_PATH: for colcon builds
# against the venv. rclpy itself needs nothing more (the ROS wheels set
# LD_LIBRARY_PATH themselves). deactivate removes both again.
TSPFL_ROOT="{root}"
export TSPFL_ROOT
_tspfl_prepend() {{
    # _tspfl_prepend VAR DIR: put DIR first in the colon list VAR, once
    local current
    eval "current=\${{$1:-}}"
    case ":$current:" in
        *":$2:"*) ;;
        *) eval "export $1=\"$2\${{current:+:\$current}}\"" ;;
    esac
}}
_tspfl_prepend AMENT_PREFIX_PATH "{venv}"
_tspfl_prepend CMAKE_PREFIX_PATH "{venv}"
unset -f _tspfl_prepend
# numba checks a cached compiled function against its own file only, not
# against the files it calls into (tspfl_core/chain.py is called by the
# planner's kernels and the compiled tracking law): a change there would
# leave stale machine code in the cache. So the cache lives in a directory
# named by a hash of every source file that uses numba; older ones are
# removed.
_tspfl_cache="{venv}/numba_cache"
_tspfl_key="$(grep -rl --include='*.py' 'import numba' "$TSPFL_ROOT/src" \
    | LC_ALL=C sort | xargs cat | sha1sum | cut -c1-12)"
export NUMBA_CACHE_DIR="$_tspfl_cache/$_tspfl_key"
if [ -d "$_tspfl_cache" ]; then
    find "$_tspfl_cache" -mindepth 1 -maxdepth 1 -type d \
        ! -name "$_tspfl_key" -exec rm -rf {{}} +
fi
unset _tspfl_cache _tspfl_key
# compiled CasADi interval functions of the trajectory optimization
# (tspfl_planner.shooting): built once per robot, keyed by their sources
export TSPFL_CACHE_DIR="{venv}/tspfl_cache"
_tspfl_deactivate() {{
    local var current entry=":{venv}:"
    for var in AMENT_PREFIX_PATH CMAKE_PREFIX_PATH; do
        eval "current=\":\${{$var:-}}:\""
        current="${{current//"$entry"/:}}"
        current="${{current#:}}"
        current="${{current%:}}"
        if [ -n "$current" ]; then eval "export $var=\"\$current\""; else unset "$var"; fi
    done
    case "${{NUMBA_CACHE_DIR:-}}" in
        "{venv}/numba_cache/"*) unset NUMBA_CACHE_DIR ;;
    esac
    case "${{TSPFL_CACHE_DIR:-}}" in
        "{venv}/tspfl_cache") unset TSPFL_CACHE_DIR ;;
    esac
    unset TSPFL_ROOT
    unset -f _tspfl_deactivate
}}
{end}
"""


def activate_text(original: str, venv: str, root: str) -> str:
    """``original`` (a venv's bin/activate) with the tspfl block and hook, once."""
    lines = original.splitlines(keepends=True)
    out, inside = [], False
    for line in lines:
        stripped = line.rstrip('\n')
        if stripped == ACTIVATE_BEGIN:
            inside = True
            continue
        if stripped == ACTIVATE_END:
            inside = False
            continue
        if inside or stripped == DEACTIVATE_HOOK:
            continue
        out.append(line)
        if stripped.startswith('deactivate () {'):
            out.append(DEACTIVATE_HOOK + '\n')
    text = ''.join(out)
    if not text.endswith('\n'):
        text += '\n'
    return text + ACTIVATE_BLOCK.format(begin=ACTIVATE_BEGIN, end=ACTIVATE_END,
                                        venv=venv, root=root)


def cmd_activate(venv: str, root: str) -> int:
    """Make ``source VENV/bin/activate`` enter the whole tspfl environment."""
    for value in (venv, root):
        if any(c in value for c in '"$`\\'):
            print(f'ERROR: cannot write {value!r} into bin/activate', file=sys.stderr)
            return 1
    path = Path(venv) / 'bin' / 'activate'
    changed = _write_if_changed(path, activate_text(path.read_text(), venv, root))
    print(f'    {path}: tspfl environment block'
          + (' (updated)' if changed else ' (unchanged)'))
    return 0


def cmd_smoke(venv: str) -> int:
    import importlib
    from ament_index_python.packages import get_package_prefix

    failures = []
    for name, build_type, path in source_packages():
        try:
            prefix = get_package_prefix(name)
            if os.path.realpath(prefix) != os.path.realpath(venv):
                failures.append(f'{name}: found in {prefix}, expected {venv}')
            if build_type == 'ament_python':
                importlib.import_module(name)
            for kind in ('msg', 'srv', 'action'):
                files = sorted((path / kind).glob(f'*.{kind}'))
                if files:
                    module = importlib.import_module(f'{name}.{kind}')
                    for f in files:
                        getattr(module, f.stem)
        except Exception as exc:  # report every package, then fail
            failures.append(f'{name}: {type(exc).__name__}: {exc}')
    if failures:
        print('ERROR: the built workspace does not work:', file=sys.stderr)
        for f in failures:
            print('    ' + f, file=sys.stderr)
        return 1
    print('    smoke check passed: every package found, imported, interfaces load')
    return 0


def main(argv: list[str]) -> int:
    commands = {
        'check-lock': cmd_check_lock,
        'fix-cmake': cmd_fix_cmake,
        'changed-packages': cmd_changed_packages,
        'record-packages': cmd_record_packages,
        'link': cmd_link,
        'activate': cmd_activate,
        'smoke': cmd_smoke,
    }
    if len(argv) < 2 or argv[1] not in commands:
        print(__doc__, file=sys.stderr)
        return 2
    return commands[argv[1]](*argv[2:])


if __name__ == '__main__':
    sys.exit(main(sys.argv))
