# /fleet/asking: fleet_bridge publishes one just before each state. The agents whose robots wait
# for a decision on the state stamped `stamp`; a policy whose agent is not listed skips that
# state (the bridge would ignore its answer). Without this message (the sim: every agent
# decides every step) every agent decides.
builtin_interfaces/Time stamp
uint32[] agents
