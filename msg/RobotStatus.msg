# One robot as fleet_bridge sees it.
string name
uint32 agent                      # the agent id (policy namespace agent_<id>)
string state                      # no_pose | waiting | driving | stale
int32 cell_x                      # game cell of its last pose (-1: none yet)
int32 cell_y
float64 pose_age_s                # seconds since its last pose (-1: none yet)
uint32 tasks_done
uint32 tasks_done_in_dc
uint32 goals                      # goals sent to it
uint32 goal_timeouts
