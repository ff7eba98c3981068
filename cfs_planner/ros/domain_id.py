"""
The check of ROS_DOMAIN_ID that the executables make before rclpy starts DDS.

Fast DDS derives its ports from the domain id and fails for ids above 232 with only
"Calculated port number is too high"; rcl refuses a value that is not a number with a
message about rcl itself. A user gets one line naming the variable instead (exit 2).
"""
import os
from typing import Mapping, Optional

# The largest domain id whose ports fit in 16 bits with Fast DDS's default port mapping.
DOMAIN_ID_MAX = 232


def domain_id_problem(environ: Optional[Mapping[str, str]] = None) -> Optional[str]:
    """Return why ROS_DOMAIN_ID in ``environ`` (default os.environ) is unusable, or None."""
    raw = (os.environ if environ is None else environ).get('ROS_DOMAIN_ID', '')
    text = raw.strip()
    if not text:
        return None   # unset or empty: rcl uses domain 0
    if not text.isdigit() or int(text) > DOMAIN_ID_MAX:
        return (f'ROS_DOMAIN_ID={raw!r} is not a domain id: use an integer in '
                f'0..{DOMAIN_ID_MAX} (0..101 avoids the ephemeral ports on Linux), or unset '
                f'it for 0')
    return None
