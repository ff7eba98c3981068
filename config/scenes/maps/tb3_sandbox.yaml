# The TurtleBot3 sandbox: a hexagonal arena with nine pillars; everything outside is
# unknown, so the arena is a hole in one big obstacle.
map: ../../../maps/tb3_sandbox.yaml
robot_radius: 0.2
start: [-2.0, -0.5]
goal: [0.5, 1.8]
