# Nav2's warehouse map (0.03 m cells; racks drawn as unknown, hence obstacles): a 60 m
# route along the aisles, corner to corner.
map: ../../../maps/warehouse.yaml
robot_radius: 0.2
start: [-13.0, -23.0]
goal: [13.0, 23.0]
