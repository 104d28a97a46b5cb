"""Configuration: the paper preset, TOML files, overrides, and every bad-input case."""

import math
import warnings

import numpy as np
import pytest

from aphi import ConfigError, load_config
from aphi.config import Remark1Warning


def test_paper_preset_values(paper):
    v = paper.vehicle
    assert v.m == 1.49 and v.g == 9.81
    np.testing.assert_allclose(np.diag(v.M_qr), [0.01708, 0.0172, 0.0274])
    # R_S^B = Rx(pi) Rz(pi/4), eq. (69)
    c = math.cos(math.pi / 4)
    Rx = np.diag([1.0, -1.0, -1.0])
    Rz = np.array([[c, -c, 0], [c, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(v.tool.R_sensor_to_body, Rx @ Rz, atol=1e-15)
    np.testing.assert_allclose(v.tool.tip_body_m, [0.1414213562, -0.1414213562, -0.2], atol=1e-9)
    assert paper.idapbc.remark1_holds


@pytest.mark.parametrize("override,needle", [
    ("idapbc.N=[0.01, -0.01, 0.02]", "idapbc.N: N must be positive definite"),
    ("idapbc.K_p=[[1,0.5,0],[0,1,0],[0,0,1]]", "idapbc.K_p: K_p must be symmetric"),
    ("idapbc.m_d=0.0", "idapbc.m_d: Input should be greater than 0"),
    ("idapbc.m_d=-1.0", "idapbc.m_d"),
    ("idapbc.K_bar_R=[0.1, 0.0, 0.1]", "idapbc.K_bar_R: K_bar_R must be positive definite"),
    ("vehicle.m=nan", "vehicle.m"),
    ("idapbc.N=[0.01, inf, 0.02]", "non-finite"),
    ("rates.control_hz=0", "rates.control_hz: Input should be greater than 0"),
    ("rates.physics_hz=-5", "rates.physics_hz"),
    ("rates.physics_hz=1500", "integer multiple"),
    ("idapbc.colour=1", "idapbc.colour: unknown key"),
    ("vehicle.tool.R_sensor_to_body=[[1,0,0],[0,1,0],[0,0,-1]]", "must be a rotation matrix"),
    ("vehicle.M_qr=[0.01, 0.02, 0.0]", "vehicle.M_qr"),
    ("tracker.K_p_pos=[1, -1, 1]", "tracker.K_p_pos: K_p_pos must be >= 0"),
    ("experiments.hover_push.push=[{profile='pulse', duration_s=0.0}]", "duration_s must be > 0"),
])
def test_bad_input_names_field_and_reason(override, needle):
    with pytest.raises(ConfigError) as info:
        load_config("paper", [override])
    assert needle in str(info.value)


def test_remark1_violation_is_reported():
    with pytest.warns(Remark1Warning, match="K_R"):
        cfg = load_config("paper", ["idapbc.k_d=50.0"])
    assert not cfg.idapbc.remark1_holds
    assert np.linalg.eigvalsh(cfg.idapbc.K_R).min() < 0


def test_toml_file_with_base_and_unknown_preset(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('base = "paper"\n[idapbc]\nk_bar_T = 0.0\nN = [0.01, 0.01, 0.03]\n')
    cfg = load_config(f)
    assert cfg.idapbc.k_bar_T == 0.0 and cfg.vehicle.m == 1.49
    np.testing.assert_allclose(np.diag(cfg.idapbc.N), [0.01, 0.01, 0.03])
    with pytest.raises(ConfigError, match="unknown preset"):
        load_config("nonexistent")
    bad = tmp_path / "bad.toml"
    bad.write_text("[idapbc\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="key=value"):
        load_config("paper", ["idapbc.k_d"])


def test_assignment_is_validated(paper):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paper.idapbc.N = np.diag([0.03, 0.03, 0.0274])
    with pytest.raises(ValueError, match="positive definite"):
        paper.idapbc.N = np.diag([0.03, -0.03, 0.0274])
