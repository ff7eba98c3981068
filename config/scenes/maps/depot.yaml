# Nav2's depot map (map_server YAML + PGM): shelves, pillars and outer walls, from a corner
# to the far side. The map's blocked cells become the obstacles; bounds are its extent.
map: ../../../maps/depot.yaml
robot_radius: 0.2
start: [3.0, 2.5]
goal: [25.0, 11.0]
