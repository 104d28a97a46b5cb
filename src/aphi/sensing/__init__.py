"""Sensing: noise models (34)/(51), the F/T sensor and its pipeline (69)-(72), observers."""

from aphi.sensing.ft_pipeline import FtPipeline, FtPipelineOutput, butterworth_sos
from aphi.sensing.ft_sensor import FtSensor
from aphi.sensing.observers import MomentumObserver, WrenchObserver

__all__ = ["FtPipeline", "FtPipelineOutput", "FtSensor", "MomentumObserver", "WrenchObserver",
           "butterworth_sos"]
