"""The controller's plan relay (tspfl_controller.plan_relay.PlanRelay): a
relay closed at once, whatever its thread was doing, leaves no helper
process behind (the autouse fixture checks the test's children too)."""

import pytest

pytestmark = pytest.mark.ros


def test_a_relay_closed_at_once_leaves_no_helper(ros_env, monkeypatch):
    from tspfl_controller.plan_relay import PlanRelay
    for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
        monkeypatch.setenv(key, ros_env[key])
    for i in range(20):
        relay = PlanRelay(f'relay_test_{i}', '/relay_test_plan', log=print,
                          env=ros_env)
        relay.close()
        relay._thread.join(timeout=10.0)
        assert not relay._thread.is_alive()
        # gone already: close() ended any helper the thread had started
        assert relay.proc is None or relay.proc.poll() is not None
