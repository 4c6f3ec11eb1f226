# Example fleet file for `fleet_bridge` (docs/FLEET.md): four robots, each with its own nav2
# stack in its namespace. A robot's agent id is its index here unless `agent` says otherwise;
# the policy of agent i (namespace agent_i) steers robot i. Topics without a leading '/' are
# relative to the robot's namespace (default /<name>).
map_frame: map
tasks_topic: /tasks          # geometry_msgs/PoseArray of task locations in the map frame
goal_timeout: 30.0           # s: a goal not reached by then is given up and a new one sent
pose_timeout: 5.0            # s: no pose for this long -> the robot is stale (others go on)
robots:
  - name: robot_a
    pose_type: amcl          # geometry_msgs/PoseWithCovarianceStamped on /robot_a/amcl_pose
  - name: robot_b
    pose_type: amcl
  - name: robot_c
    pose_type: odometry      # nav_msgs/Odometry on /robot_c/odom (map-frame poses only)
  - name: robot_d
    namespace: /warehouse/robot_d
    pose_topic: odom
    goal_topic: goal_pose    # nav2's bt_navigator subscribes to goal_pose in its namespace
