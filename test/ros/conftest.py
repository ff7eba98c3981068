"""The in-process ROS fixture: a fresh rclpy context per harness, torn down after the test."""
import pytest


@pytest.fixture
def ros_harness():
    """
    Make a fresh rclpy context with a node under test and a probe node, torn down after.

    ``ros_harness(node_factory, **parameters)`` returns a :class:`ros_fixtures.Harness`;
    several may be made in one test (each has its own context).
    """
    from ros_fixtures import Harness  # rclpy is imported only by the tests that need it
    made = []

    def make(node_factory=None, **parameters):
        harness = Harness(node_factory, parameters)
        made.append(harness)
        return harness

    yield make
    for harness in made:
        harness.close()
