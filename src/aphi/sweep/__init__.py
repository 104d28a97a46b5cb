"""Parameter sweeps: specs, batched chunked execution (in process or on Dask), plots."""

from aphi.sweep.runner import SweepResult, run_chunk, run_sweep
from aphi.sweep.spec import SweepSpec, load_spec, samples

__all__ = ["SweepResult", "SweepSpec", "load_spec", "run_chunk", "run_sweep", "samples"]
