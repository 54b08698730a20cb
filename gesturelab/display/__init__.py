"""Jupyter widgets for gesturelab: the only package that imports widget libraries.

`PenPad` (write letters, browser-clock timing and pen pressure),
`FeaturesPanel` (features, calibration ranges, parameters, weights),
`CalibrationWizard` and `Workbench`, which wires them to the pipeline, the
avatar and the trajectory plots.
"""

from .pad import PenPad, PointerCapture
from .panel import FeaturesPanel
from .wizard import CalibrationSession, CalibrationWizard
from .workbench import TrajectoryPlots, Workbench

__all__ = [
    "CalibrationSession",
    "CalibrationWizard",
    "FeaturesPanel",
    "PenPad",
    "PointerCapture",
    "TrajectoryPlots",
    "Workbench",
]
