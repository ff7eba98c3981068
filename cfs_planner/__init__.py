"""cfs_planner: Convex Feasible Set path planning for polygonal scenes, with a ROS 2 node."""
