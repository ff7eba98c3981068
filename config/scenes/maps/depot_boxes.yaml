# The depot map with two boxes added as polygons (as a costmap layer would add them): the
# scene's own obstacles block the open hall between the start and the goal of depot.yaml.
map: ../../../maps/depot.yaml
robot_radius: 0.2
start: [3.0, 2.5]
goal: [25.0, 11.0]
obstacles:
  - {id: 1, points: [[9.0, 4.0], [11.0, 4.0], [11.0, 9.0], [9.0, 9.0]]}
  - {id: 2, points: [[14.0, 7.0], [20.0, 7.0], [20.0, 8.5], [14.0, 8.5]]}
