# A U-shaped trap around the start, opening away from the goal (to the left).
# The straight start-goal line runs into the bottom of the U. The global initialisation
# leaves through the opening and plans round the trap in a couple of iterations; the seed's
# straight initialisation, whose blocked points are pushed vertically, needs tens of
# iterations to work its way out and ends longer. (A deeper trap, where the straight line
# stays stuck, is in test/test_planner.py.)
frame_id: map
bounds: {min: [0, 0], max: [12, 8]}
start: [4.5, 4]
goal: [11, 4]
robot_radius: 0.0
obstacles:
  - {id: 1, points: [[3, 2], [6.5, 2], [6.5, 6], [3, 6], [3, 5.4], [5.9, 5.4], [5.9, 2.6], [3, 2.6]]}
  - {id: 2, points: [[8.5, 0], [9.2, 0], [9.2, 2.8], [8.5, 2.8]]}
