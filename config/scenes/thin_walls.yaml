# Long thin walls (0.1 m to 0.12 m) at angles between start and goal. A path of
# points can hop over a thin wall when only the points are constrained; here every
# segment is constrained, so the path has to go round the wall ends.
frame_id: map
bounds: {min: [0, 0], max: [12, 8]}
start: [0.5, 0.5]
goal: [11.5, 7.5]
robot_radius: 0.0
obstacles:
  - {id: 1, points: [[1.557, -0.02], [3.857, 6.48], [3.743, 6.52], [1.443, 0.02]]}
  - {id: 2, points: [[5.442, 8.013], [3.942, 1.513], [4.058, 1.487], [5.558, 7.987]]}
  - {id: 3, points: [[6.045, -0.021], [8.845, 5.979], [8.755, 6.021], [5.955, 0.021]]}
  - {id: 4, points: [[9.551, 8.011], [8.151, 2.011], [8.249, 1.989], [9.649, 7.989]]}
  - {id: 5, points: [[9.022, 1.455], [11.022, 2.455], [10.978, 2.545], [8.978, 1.545]]}
