"""Two processes talk tspfl_msgs over real DDS, on this run's own domain."""

import pytest

from conftest import HELPERS

pytestmark = pytest.mark.ros


def test_publisher_to_subscriber(launch):
    listener = launch.script(HELPERS / 'listener.py', '--messages', '3', '--timeout', '30')
    listener.wait_for_output(r'^READY', timeout=30.0)
    talker = launch.script(HELPERS / 'talker.py', '--period', '0.1')
    rc = listener.wait(timeout=45.0)
    assert rc == 0, listener.describe() + '\n' + talker.describe()
    assert 'MISMATCH' not in listener.output()
    assert listener.output().count(' MATCH') >= 3
    assert talker.is_running(), talker.describe()


def test_transient_local_late_joiner(launch):
    """/plan is transient-local: a subscriber that starts late still gets the last plan."""
    talker = launch.script(HELPERS / 'talker.py', '--count', '2', '--period', '0.05',
                           '--durability', 'transient_local')
    talker.wait_for_output(r'^PUBLISHED 1$', timeout=30.0)
    listener = launch.script(HELPERS / 'listener.py', '--messages', '1', '--timeout', '30',
                             '--durability', 'transient_local')
    rc = listener.wait(timeout=45.0)
    assert rc == 0, listener.describe() + '\n' + talker.describe()
    # depth 1: only the last message is kept for late joiners
    assert 'RECEIVED 1 MATCH' in listener.output(), listener.describe()
    assert 'RECEIVED 0' not in listener.output(), listener.describe()


def test_plan_swing_up_service_between_processes(launch):
    server = launch.script(HELPERS / 'plan_server.py')
    server.wait_for_output(r'^READY', timeout=30.0)
    client = launch.script(HELPERS / 'plan_client.py', '--timeout', '30')
    rc = client.wait(timeout=60.0)
    assert rc == 0, client.describe() + '\n' + server.describe()
    out = client.output()
    assert 'VALID MATCH' in out
    assert 'INVALID REFUSED start_position' in out
    # the answers came from the other process, which keeps serving after a bad request
    server.wait_for_output(r'^SERVED 5 6$', timeout=5.0)
    server.wait_for_output(r'^SERVED 6 1$', timeout=5.0)
    assert server.is_running(), server.describe()
    # SIGINT (Ctrl-C) ends a node cleanly with the Jazzy idiom
    assert server.stop(timeout=10.0) == 0, server.describe()
    assert not server.orphans_killed


def test_other_domain_is_not_heard(launch, ros_domain_id):
    """A publisher on another (claimed, so unused) domain never reaches this run's subscriber."""
    from conftest import _claim_domain_id
    other, lock = _claim_domain_id()
    try:
        assert other != ros_domain_id
        topic = f'/tspfl_test/isolation_{ros_domain_id}_{other}'
        talker = launch.script(HELPERS / 'talker.py', '--topic', topic, '--period', '0.05',
                               env={'ROS_DOMAIN_ID': str(other)})
        talker.wait_for_output(r'^PUBLISHED 3$', timeout=30.0)
        listener = launch.script(HELPERS / 'listener.py', '--topic', topic, '--messages', '1',
                                 '--timeout', '3')
        assert listener.wait(timeout=30.0) == 2, listener.describe()  # 2 = timed out, nothing heard
        assert 'RECEIVED' not in listener.output()
        assert talker.is_running()
    finally:
        lock.close()
