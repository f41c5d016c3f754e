"""Calibration: a designed controller's constants by name, unit and range.

``names``  the constants of a design (the one naming shared by the generated C, the A2L,
           DCM/CDFX files, HEX patching and the ECU's live calibration)
"""

from __future__ import annotations

from .names import CalibrationError, Constant, constants

__all__ = ["CalibrationError", "Constant", "constants"]
