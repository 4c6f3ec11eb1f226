"""sfda_ros: sfDA7-X / sfDA6-X multi-agent object collection on ROS 2."""
