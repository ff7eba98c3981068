"""Test-wide settings: each pytest process talks DDS on its own domain, on loopback only."""
import os
import random

from hypothesis import settings

# Property tests are reproducible by default: the same examples on every run, so CI does not
# flake on a newly drawn case. HYPOTHESIS_PROFILE=explore draws new examples (for hunting).
settings.register_profile('ci', derandomize=True, database=None, deadline=None,
                          print_blob=True)
settings.register_profile('explore', deadline=None)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'ci'))

# Set before any test imports rclpy, so in-process contexts and child processes inherit it.
# A random domain per pytest process keeps parallel runs (two clones, CI and a developer) apart.
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)
