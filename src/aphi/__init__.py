"""aphi: aerial physical interaction with quadrotors through IDA-PBC.

Implements Yuksel, Secchi, Buelthoff and Franchi, "Aerial physical interaction via IDA-PBC"
(IJRR 2019) with the corrections to the printed equations written out in
docs/derivations.md ("derivations" in the docstrings).
"""

from aphi._numba_cache import ensure_fresh_kernel_cache

ensure_fresh_kernel_cache()

from aphi.config import AphiConfig, ConfigError, load_config  # noqa: E402
from aphi.control import IdaPbc, IdaPbcComponents, PositionTracker  # noqa: E402
from aphi.model import SingularAttitudeError  # noqa: E402
from aphi.sensing import FtPipeline, FtSensor, MomentumObserver, WrenchObserver  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "AphiConfig",
    "ConfigError",
    "FtPipeline",
    "FtSensor",
    "IdaPbc",
    "IdaPbcComponents",
    "MomentumObserver",
    "PositionTracker",
    "SingularAttitudeError",
    "WrenchObserver",
    "__version__",
    "load_config",
]
