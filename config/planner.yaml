# Parameters of the cfs_planner node (planner_node). Load with
#   ros2 run cfs_planner planner_node --ros-args --params-file <share>/config/planner.yaml
# Every parameter is listed with its default. Doubles must be written with a decimal point
# (0.0, not 0): ROS parameters are typed. Changes at run time (ros2 param set) are validated
# (an out-of-range or inconsistent value is refused with a reason and the old value kept)
# and apply from the next plan, which runs at once when a start and a goal are known.
cfs_planner:
  ros__parameters:
    # Planning frame. A message whose non-empty header.frame_id differs is refused with a
    # warning (there is no TF lookup). The Path and the markers are stamped with it.
    frame_id: map
    # The closed rectangle the robot stays in: [min_x, min_y, max_x, max_y] in metres, min
    # below max on both axes. Ignored when scene_file is set (the file's bounds are used)
    # and while a map is held (its extent is).
    bounds: [0.0, 0.0, 10.0, 6.0]
    # Optional scene YAML (the cfs_planner.core.scene_file format): bounds and static obstacles
    # that stay through ~/clear_obstacles, and its map if it names one (the map layer until
    # another map arrives); its start, goal and robot_radius are ignored.
    # Topic obstacles may not reuse a static obstacle's id. Empty: no static map.
    scene_file: ''
    # Radius of the disc robot in metres, [0, 100].
    robot_radius: 0.0
    # Interior waypoints between start and goal (the Path has num_waypoints + 2 poses, or
    # more when a warm start keeps its corners), [1, 10000].
    num_waypoints: 50
    # Objective a*length^2 terms + b*distance to the reference + c*smoothness, each in
    # [0, 1e6]; weight_length must be > 0.
    weight_length: 1.0
    weight_reference: 0.01
    weight_smoothness: 0.0
    # polygon: exact convex pieces of every obstacle; circle: the seed paper's circles.
    obstacle_model: polygon
    # global: a visibility-graph path around the obstacles; straight: the seed's line.
    initialization: global
    # length: each QP weights the segments' squared lengths by the reference's mean spacing
    # over their own length, so the loop shortens the path; squared: the seed's plain sum.
    objective: length
    # Longest segment of the published Path in metres: points are added along the planned
    # segments after the optimisation (one map cell, as Nav2's planners return a pose per
    # cell); 0 publishes the planned waypoints only. 0 or [0.001, 100].
    path_resolution: 0.05
    # CFS iterations (one QP each) per plan, [1, 10000].
    max_iterations: 50
    # Stop when the relative cost decrease falls below this, [0, 1].
    tolerance: 0.001
    # Time budget of one plan in seconds, [0, 3600]; 0 means none.
    time_budget: 0.0
    # Coalescing: plan once no change (obstacle, pose, goal, parameter) has arrived for
    # plan_quiet_period seconds, and at the latest plan_max_delay seconds after the first
    # unplanned change even while messages keep coming. Both in [0, 60].
    plan_quiet_period: 0.05
    plan_max_delay: 0.5
    # Publish ~/markers (visualization_msgs/MarkerArray for RViz) after every plan, and
    # ~/static_markers (the map's and scene file's outlines) when they change.
    publish_markers: true
    # Maps (from map_topic and ~/load_map): a cell at or above occupied_threshold (1..100)
    # is an obstacle; unknown cells (-1) are obstacles unless allow_unknown. A change
    # converts the map held again. A scene file's map keeps the file's own allow_unknown.
    occupied_threshold: 65
    allow_unknown: false
    # nav_msgs/OccupancyGrid topic (reliable, transient local, depth 1, as map_server and
    # slam_toolbox publish) whose map is the map layer; a new map replaces it. While a map
    # is held, its extent is the planning region. Empty disables it. Read at start-up only.
    map_topic: map
    # nav_msgs/Odometry topic that tracks the current pose (it must be in frame_id; it does
    # not trigger a plan by itself). Empty disables it. Read at start-up only.
    odom_topic: odom
    # Keep-last depth of the reliable obstacles subscription: the largest burst the node
    # absorbs while it is busy planning. Read at start-up only, [1, 1000000].
    obstacles_qos_depth: 100
