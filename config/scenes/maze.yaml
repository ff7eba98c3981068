# Zig-zag walls from the floor and the ceiling alternately, touching the boundary:
# the only way from start to goal snakes through five gaps. The straight line
# crosses every wall; the global initialisation finds the snake.
frame_id: map
bounds: {min: [0, 0], max: [12, 6]}
start: [0.5, 0.5]
goal: [11.5, 0.5]
robot_radius: 0.0
obstacles:
  - {id: 1, points: [[2, 0], [2.3, 0], [2.3, 4.6], [2, 4.6]]}
  - {id: 2, points: [[4, 1.4], [4.3, 1.4], [4.3, 6], [4, 6]]}
  - {id: 3, points: [[6, 0], [6.3, 0], [6.3, 4.6], [6, 4.6]]}
  - {id: 4, points: [[8, 1.4], [8.3, 1.4], [8.3, 6], [8, 6]]}
  - {id: 5, points: [[10, 0], [10.3, 0], [10.3, 4.6], [10, 4.6]]}
