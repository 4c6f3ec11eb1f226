"""Errors shared by the core and the ROS layer, in a module that imports nothing heavy (a
scripted policy node never imports torch)."""


class CheckpointError(RuntimeError):
    """A checkpoint file is missing, unreadable, of the wrong format or inconsistent, or cannot
    drive the agent it was given to."""
