# /fleet/asking: fleet_bridge publishes one just before each state. The agents whose robots wait
# for a decision on the state stamped `stamp`; a policy whose agent is not listed skips that
# state (the bridge would ignore its answer). Without this message (the sim: every agent
# decides every step) every agent decides.
builtin_interfaces/Time stamp
uint32[] agents
# The goal cells of the robots driving (grid cells of the state, x and y of each). The bridge
# refuses a goal onto one of them, onto a robot's cell or onto a wall (the robot then waits),
# so a policy asked here does not pick one while another move is open.
uint32[] reserved_x
uint32[] reserved_y
