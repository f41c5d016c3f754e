"""Calibration: a designed controller's constants by name, unit and range, and as files.

``names``  the constants of a design (the one naming shared by the generated C, the A2L,
           DCM/CDFX files, HEX patching and the ECU's live calibration)
``dcm``    DAMOS DCM 2.0 text (``FESTWERT``, ``FESTWERTEBLOCK``), written and read
``cdfx``   ASAM CDF 2.0 XML (``VALUE``, ``VAL_BLK``), written and read
``files``  a design's constants as a DCM or CDFX file (:func:`write_calibration`), read
           back (:func:`read_calibration`) and put into a design (:func:`apply_calibration`,
           :func:`load_calibration`: ``--calibration FILE`` on the command line)
"""

from __future__ import annotations

from .dcm import CalibrationFileError
from .files import apply_calibration, load_calibration, read_calibration, write_calibration
from .names import CalibrationError, Constant, constants

__all__ = [
    "CalibrationError",
    "CalibrationFileError",
    "Constant",
    "apply_calibration",
    "constants",
    "load_calibration",
    "read_calibration",
    "write_calibration",
]
