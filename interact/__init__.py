"""interact: physical interaction with keyframe-animated virtual characters.

The package wires ``devices`` (hardware and mock force sources), ``sim`` (MuJoCo world,
controller, keyframe animation) and ``render`` (moderngl) into one command-line tool.
"""

__version__ = "0.1.0"
