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

__all__ = [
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
]
