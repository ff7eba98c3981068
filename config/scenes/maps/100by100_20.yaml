# Nav2's planner benchmark map 100by100_20 (100 m x 100 m, 20 % of it circles, squares and
# crosses; negate: 1): a diagonal across the field.
map: ../../../maps/100by100_20.yaml
robot_radius: 0.2
start: [10.0, 10.0]
goal: [90.0, 90.0]
