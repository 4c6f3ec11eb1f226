# /sim/summary: one finished episode, as fields (ros2 topic echo, rosbag, plotting tools).
# /sim/episode keeps the full JSON (collections, trajectories, latencies, counters).
builtin_interfaces/Time stamp     # sim time of state 0 of the next episode
uint32 episode
uint32 steps
uint32 seed
string map
uint32 objects                    # team total
uint32 objects_in_dc              # team total inside the collector's own DC
float64 reward                    # team total
float64 wall_s                    # wall seconds the episode took
float64 decision_latency_p50_ms   # lockstep: state published -> goal received, all agents
float64 decision_latency_p99_ms
AgentEpisode[] agents             # index = agent id
