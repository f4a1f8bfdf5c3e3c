"""Motion: the planner (timing, interpolation), the pose checks, and the gate every move goes through."""
from .gate import MotionGate

__all__ = ["MotionGate"]
