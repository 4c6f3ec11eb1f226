# One agent's figures over one episode of the object collection game.
uint32 objects          # objects collected anywhere
uint32 objects_in_dc    # objects collected inside the agent's own DC (only these earn reward)
float64 reward
uint32 collisions       # blocked moves (wall or another agent)
uint32 late             # lockstep: states it answered after action_timeout (it held still)
uint32 rejected         # goals the sim refused (malformed, not adjacent, stale, future)
uint32 holds            # explicit holds (a goal on its own cell)
uint32 dc_changes       # DC changes that took effect during the episode
