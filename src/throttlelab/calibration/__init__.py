"""Calibration: a designed controller's constants by name, unit and range, and as files.

``names``  the constants of a design (the one naming shared by the generated C, the A2L,
           DCM/CDFX files, HEX patching and the ECU's live calibration)
``dcm``    DAMOS DCM 2.0 text (``FESTWERT``, ``FESTWERTEBLOCK``), written and read
``cdfx``   ASAM CDF 2.0 XML (``VALUE``, ``VAL_BLK``), written and read
``files``  a design's constants as a DCM or CDFX file (:func:`write_calibration`), read
           back (:func:`read_calibration`) and put into a design (:func:`apply_calibration`,
           :func:`load_calibration`: ``--calibration FILE`` on the command line)
``a2l``    the ASAP2 1.7 description of a design's constants (``codegen --a2l``, the ECU's
           calibration memory)
``elf``    addresses and types of the built C's calibration struct (DWARF, pyelftools)
``hexpatch``  an Intel HEX / S-record image patched at the A2L's addresses (bincopy); the
           A2L reader the live calibration uses too
``live``   a running ECU's constants read and written over XCP (pyxcp)

``a2l``, ``elf``, ``hexpatch`` and ``live`` need the rig extra's packages only when used.
"""

from __future__ import annotations

from .a2l import A2lWriteError, a2l_for_build, a2l_text
from .dcm import CalibrationFileError
from .files import apply_calibration, load_calibration, read_calibration, write_calibration
from .names import CalibrationError, Constant, constants

__all__ = [
    "A2lWriteError",
    "CalibrationError",
    "CalibrationFileError",
    "Constant",
    "a2l_for_build",
    "a2l_text",
    "apply_calibration",
    "constants",
    "load_calibration",
    "read_calibration",
    "write_calibration",
]
