# /fleet/status: fleet_bridge's report, every status_period seconds.
builtin_interfaces/Time stamp
RobotStatus[] robots              # index = agent id
uint32 open_tasks
uint32 goal_latency_count         # goals in the window the percentiles cover
float64 goal_latency_p50_ms       # pose that reached a goal in -> next goal out
float64 goal_latency_p95_ms
# the same over the goals that were the policy's first answer after the robot reached its goal
# (no hold, blocked or wall answer refused before it, each of which makes the robot wait 0.2 s
# by the game's rule): the decision pipeline's own latency
uint32 goal_latency_first_count
float64 goal_latency_first_p50_ms
float64 goal_latency_first_p95_ms
string[] counter_names            # refused input and events (pose_frame, goal_wall, ...)
uint32[] counter_values
