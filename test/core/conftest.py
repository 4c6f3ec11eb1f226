"""Core tests run without ROS; make the helpers beside this file importable."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
