"""
Occupancy-grid maps in the core: map_server files, the grid value type, grid -> polygons.

:mod:`.grid` holds :class:`~.grid.GridMap` (a nav_msgs/OccupancyGrid's content) and the
blocked-cell rule, :mod:`.map_file` reads a map_server YAML and its image, and
:mod:`.polygons` turns the blocked cells into obstacle polygons that cover every one of
them. No ROS here.
"""
