"""Host-side plant simulation: the exact model integrated in time, for closed-loop checks."""
from .plant import Plant, rk4_step

__all__ = ["Plant", "rk4_step"]
