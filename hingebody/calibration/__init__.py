"""Calibration across model arrays (seed 000, Fender et al.): a substitute calibrated on several
design variants at once and validated on others, on the identification machinery.

:mod:`.variants` (variants, the array of models, references), :mod:`.procedure` (:func:`calibrate`),
:mod:`.spec_reader` (the TOML spec), :mod:`.report` (result.json, r2.json, validation.csv, tables, the
Fig. 15 scatter). It imports :mod:`hingebody.identification`; nothing there imports it.
"""

from __future__ import annotations

from .procedure import calibrate
from .spec_reader import load_calibration
from .variants import Calibration, Variant, latin_hypercube

__all__ = ["Calibration", "Variant", "calibrate", "latin_hypercube", "load_calibration"]
