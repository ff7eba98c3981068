# The map scenario of `make demo`: Nav2's depot map, from the open hall on the left into the
# aisle between the two rows of shelves (a 23 m route with a corner at the aisle's mouth).
# The demo then drops an obstacle into the aisle, and the replan goes round a row of shelves.
map: ../../../maps/depot.yaml
robot_radius: 0.2
start: [3.0, 2.5]
goal: [26.3, 4.4]
