"""gesturelab: a written letter picks an avatar gesture, the way it was written shapes it.

Pipeline stages, one module each:

ink -> features -> calibration -> recognition -> mapping -> synthesis -> display
tracker -> joints -> prototypes

The core (everything but ``gesturelab.display`` and ``gesturelab.tracker``'s
serial port) needs only numpy and scipy.
"""

from . import quat
from .motion import Motion, PrototypeSet, Skeleton, vertices
from .synthesis import Synthesizer, synthesize, vertex_weights

__all__ = [
    "Motion",
    "PrototypeSet",
    "Skeleton",
    "Synthesizer",
    "quat",
    "synthesize",
    "vertex_weights",
    "vertices",
]

__version__ = "0.1.0"
