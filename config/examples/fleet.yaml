# Three stand-in robots for the walk-through of docs/FLEET.md (the fleet file format is in that
# doc): robot k is driven by the policy of agent_k. robot_a and robot_b report AMCL poses,
# robot_c odometry in the map frame, each in its own namespace (/robot_a, ...).
map_frame: map
tasks_topic: /tasks
goal_timeout: 10.0
pose_timeout: 5.0
robots:
  - name: robot_a
    pose_type: amcl
  - name: robot_b
    pose_type: amcl
  - name: robot_c
    pose_type: odometry
