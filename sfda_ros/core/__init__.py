"""ROS-free core: the game, observations, networks and learner (numpy + torch only)."""
