"""The control laws of the paper's Section 3, the numerical reference for the generated C.

Each law has `initial_state()` and `step(state, q, qd, qr, qdr, qddr) -> tau`
(angles in rad, torques in N m; the adaptive laws update their estimates in
`state` in place, integrated at the controller rate `gains.dt`).
"""
from .adaptive import SimplifiedAdaptiveLaw
from .common import lyapunov
from .exact import ExactLaw
from .exact_adaptive import ExactAdaptiveLaw
from .gains import Gains, load_gains, make_gains
from .robust import SimplifiedLaw

LAWS = ("exact", "exact-adaptive", "simplified", "robust", "adaptive")

__all__ = ["LAWS", "ExactAdaptiveLaw", "ExactLaw", "Gains", "SimplifiedAdaptiveLaw", "SimplifiedLaw", "load_gains",
           "lyapunov", "make_gains"]
