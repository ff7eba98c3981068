# Obstacles that touch each other (shared edges, a shared vertex) and the boundary
# (flush with the floor, the ceiling and the right wall). The planner must not slip
# through the zero-width seams between touching obstacles.
frame_id: map
bounds: {min: [0, 0], max: [10, 6]}
start: [0.5, 0.5]
goal: [9.5, 2]
robot_radius: 0.0
obstacles:
  - {id: 1, points: [[2, 0], [3, 0], [3, 2.5], [2, 2.5]]}
  - {id: 2, points: [[3, 0], [4, 0], [4, 1.5], [3, 1.5]]}
  - {id: 3, points: [[4, 1.5], [5, 3], [4, 3]]}
  - {id: 4, points: [[6, 3.5], [7.5, 3.5], [7.5, 6], [6, 6]]}
  - {id: 5, points: [[7.5, 3.5], [8.5, 2.5], [8.5, 4.5]]}
  - {id: 6, points: [[8.5, 0], [10, 0], [10, 1], [8.5, 1]]}
  - {id: 7, points: [[2, 4], [3, 4], [3, 5]]}
  - {id: 8, points: [[3, 4], [4, 4], [4, 5], [3, 5]]}
