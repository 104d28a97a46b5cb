"""Configuration: pydantic models, shipped TOML presets, loading and overrides."""

from aphi.config.loader import (
    ConfigError,
    apply_overrides,
    config_from_dict,
    list_presets,
    load_config,
)
from aphi.config.models import (
    AphiConfig,
    HoverPushConfig,
    IdaPbcConfig,
    RatesConfig,
    Remark1Warning,
    ToolConfig,
    TrackerConfig,
    VehicleConfig,
    WrenchProfileConfig,
)
from aphi.config.stacks import STACKS, with_stack

__all__ = [
    "STACKS",
    "AphiConfig",
    "ConfigError",
    "HoverPushConfig",
    "IdaPbcConfig",
    "RatesConfig",
    "Remark1Warning",
    "ToolConfig",
    "TrackerConfig",
    "VehicleConfig",
    "WrenchProfileConfig",
    "apply_overrides",
    "config_from_dict",
    "list_presets",
    "load_config",
    "with_stack",
]
