"""
How far the global search keeps from obstacles, beyond the robot radius.

The search's path must lie strictly inside the CFS constraints (radius + safety margin),
so it grows obstacles a little more; these numbers say how much, and how far its round
corners may stand out.
"""

# The search inflates obstacles by robot_radius + SEARCH_MARGIN_FACTOR * safety_margin, so
# the initial path is strictly inside the CFS constraints (radius + safety_margin).
SEARCH_MARGIN_FACTOR = 3.0

MIN_SEARCH_MARGIN = 1e-6

# How far the round corners of the global search may exceed the true ones, as a share of
# the robot radius (when that is more than the search margin): fewer corner vertices,
# fewer nodes to expand (the CFS loop then fits the path to the true shapes).
ARC_EXCESS = 0.05

# The least search margin, in float tolerances (1e-9 of the scene size).
ZERO_WIDTH_FACTOR = 4.0


def search_margin(config) -> float:
    """Return the clearance beyond the radius that the global search keeps."""
    sm = float(getattr(config, 'safety_margin', 1e-3)) if config is not None else 1e-3
    return max(SEARCH_MARGIN_FACTOR * sm, MIN_SEARCH_MARGIN)


def search_excess(scene, config) -> float:
    """Return how far the global search's round corners may exceed the true ones."""
    return max(search_margin(config), ARC_EXCESS * float(scene.robot_radius))
