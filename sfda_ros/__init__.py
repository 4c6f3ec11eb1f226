"""sfda_ros: sfDA7-X / sfDA6-X multi-agent object collection on ROS 2.

The interfaces of msg/ are generated into this package by the colcon build (sfda_ros.msg, in
install/). `extend_path` lets a source checkout that comes first on sys.path still find them
there, so tests and tools run from the sources with the built interfaces.
"""
import pkgutil

__path__ = pkgutil.extend_path(__path__, __name__)
