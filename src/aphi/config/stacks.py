"""Flight stacks: what stands between the controller and the true vehicle.

* ``ideal``: the configuration as it is (in the ``paper`` preset: the plant receives
  ``[u_t, u_r]`` exactly, and the controller sees the true state plus the noise (34)).
* ``realistic``: the same configuration with the rotor model on (allocation to four rotor
  speeds with limits and priority saturation, first-order motors, ``vehicle.rotors``), the
  state estimated by the UKF from the IMU and motion capture (``sensing.state_source =
  "estimated"``; models in ``sensing.imu``, ``sensing.mocap``, ``sensing.ukf``) and, unless you
  set ``actuator_compensation.method``, the motor lag compensated by ``rotor_speed_feedback``
  on the controller's motor model: in the hover-push scans it holds the commanded inertia
  closest of the methods, with the smallest energy residual, also with the model's time
  constant off, and it needs no telemetry (docs: actuator compensation). With
  ``control.law = "indi"`` no compensation is set: INDI feeds the delivered torque back
  itself.
"""

from __future__ import annotations

from typing import Literal

from pydantic import ValidationError

from aphi.config.explicit import get_path, is_explicit
from aphi.config.models import AphiConfig

__all__ = ["STACKS", "Stack", "with_stack"]

Stack = Literal["ideal", "realistic"]
STACKS: tuple[Stack, ...] = ("ideal", "realistic")


def with_stack(cfg: AphiConfig, stack: str) -> AphiConfig:
    """A copy of ``cfg`` with the flight stack ``stack``.

    Parameters
    ----------
    cfg : AphiConfig
        The configuration (not changed).
    stack : str
        ``ideal`` (unchanged) or ``realistic`` (rotor model, estimated state, ...); a setting
        the user made explicitly that the stack would change is refused.
    """
    if stack not in STACKS:
        raise ValueError(f"stack must be one of {', '.join(STACKS)}, got {stack!r}")
    out = cfg.model_copy(deep=True)
    if stack == "realistic":
        for path, value in (("vehicle.rotors.enabled", True),
                            ("sensing.state_source", "estimated")):
            if is_explicit(cfg, path) and get_path(cfg, path) != value:
                raise ValueError(f"the realistic stack sets {path} = {value!r}, but you set it "
                                 f"to {get_path(cfg, path)!r}; drop one of the two")
        out.vehicle.rotors.enabled = True
        if not is_explicit(cfg, "actuator_compensation.method") and cfg.control.law == "idapbc":
            # (INDI feeds the delivered torque back itself: no compensation of its input)
            out.actuator_compensation.method = "rotor_speed_feedback"
        try:
            out.sensing.state_source = "estimated"
        except ValidationError as exc:
            why = "; ".join(str(e["msg"]).removeprefix("Value error, ") for e in exc.errors())
            raise ValueError(f"the realistic stack cannot run on this config: sensing.{why}"
                             ) from None
    return out
