"""Test-wide settings: each pytest process talks DDS on its own domain, on loopback only."""
import os
import random

# Set before any test imports rclpy, so in-process contexts and child processes inherit it.
# A random domain per pytest process keeps parallel runs (two clones, CI and a developer) apart.
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)
