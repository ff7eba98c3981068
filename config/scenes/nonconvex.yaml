# Non-convex obstacles: an L, a C (opening towards the goal), a five-pointed star,
# a concave arrowhead and an inverted T. The polygon model splits each into convex
# pieces; the circle model covers them with the seed's small circles.
frame_id: map
bounds: {min: [0, 0], max: [14, 8]}
start: [0.5, 4]
goal: [13.5, 4]
robot_radius: 0.0
obstacles:
  - {id: 1, points: [[2, 1], [4.5, 1], [4.5, 1.8], [2.8, 1.8], [2.8, 5], [2, 5]]}
  - {id: 2, points: [[6, 2], [8.5, 2], [8.5, 2.7], [6.7, 2.7], [6.7, 5.3], [8.5, 5.3], [8.5, 6], [6, 6]]}
  - {id: 3, points: [[11, 6.1], [10.647, 4.985], [9.478, 4.994], [10.429, 4.315], [10.06, 3.206], [11, 3.9], [11.94, 3.206], [11.571, 4.315], [12.522, 4.994], [11.353, 4.985]]}
  - {id: 4, points: [[3.5, 6.2], [5, 7.6], [5.6, 6.4], [4.6, 6.8]]}
  - {id: 5, points: [[9.5, 0.5], [12.5, 0.5], [12.5, 1.1], [11.3, 1.1], [11.3, 2.4], [10.7, 2.4], [10.7, 1.1], [9.5, 1.1]]}
