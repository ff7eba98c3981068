# A disc robot of radius 0.4 m. The first wall has a 0.7 m gap: a point would pass,
# the robot does not, so its path must use the 1.0 m gap between the wall's top and
# the ceiling or the second wall's 1.2 m gap route. Every obstacle is inflated by the
# radius exactly, and the bounds are shrunk by it.
frame_id: map
bounds: {min: [0, 0], max: [10, 6]}
start: [1, 1]
goal: [9, 1]
robot_radius: 0.4
obstacles:
  - {id: 1, points: [[3, 0], [4, 0], [4, 2.6], [3, 2.6]]}
  - {id: 2, points: [[3, 3.3], [4, 3.3], [4, 5], [3, 5]]}
  - {id: 3, points: [[6, 0], [7, 0], [7, 1.8], [6, 1.8]]}
  - {id: 4, points: [[6, 3], [7, 3], [7, 6], [6, 6]]}
  - {id: 5, points: [[8.778, 4.448], [8.411, 4.788], [7.933, 4.64], [7.822, 4.152], [8.189, 3.812], [8.667, 3.96]]}
