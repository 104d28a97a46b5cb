"""Control: pre-compensation (8), IDA-PBC (29) with Remark 1, position tracker (73)-(76)."""

from aphi.control.idapbc import IdaPbc, IdaPbcComponents, idapbc_components, idapbc_plant_input
from aphi.control.precompensation import precompensation
from aphi.control.tracker import PositionTracker, position_tracker, soft_saturation

__all__ = [
    "IdaPbc",
    "IdaPbcComponents",
    "PositionTracker",
    "idapbc_components",
    "idapbc_plant_input",
    "position_tracker",
    "precompensation",
    "soft_saturation",
]
