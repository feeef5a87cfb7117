"""docs/parameters.md is what tools/gen_parameters.py generates from the
nodes' own declarations: a parameter added, removed or changed without
regenerating the page fails here."""

import subprocess
import sys

import pytest

from conftest import REPO


@pytest.mark.slow
def test_parameters_page_is_up_to_date(ros_env):
    result = subprocess.run([sys.executable, str(REPO / 'tools' / 'gen_parameters.py'), '--check'],
                            cwd=REPO, env=ros_env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, (
        'docs/parameters.md is out of date: run python tools/gen_parameters.py\n'
        + result.stdout[-4000:] + result.stderr[-2000:])


def test_the_generator_documents_every_node():
    sys.path.insert(0, str(REPO / 'tools'))
    try:
        import gen_parameters
    finally:
        sys.path.pop(0)
    page = (REPO / 'docs' / 'parameters.md').read_text()
    for name, package, exe, _, _ in gen_parameters.NODES:
        assert f'## {name}: {exe} ({package})' in page
    assert gen_parameters.unit_of('s of sim time between messages') == 's of sim time'
    assert gen_parameters.unit_of('seed used when a request leaves it at 0') == ''
    assert gen_parameters.unit_of('rad/s, joint speed') == 'rad/s'
