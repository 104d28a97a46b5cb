"""A user's explicit setting is never silently overridden: experiments run the model with
their own values only where the user set nothing, refuse conflicts and per-case entries, and
say when the user's value replaced theirs."""

import numpy as np
import pytest

from aphi import ConfigError, load_config
from aphi.config.explicit import explicit_paths, is_explicit
from aphi.experiments import REGISTRY, ceiling, estimation, hover_push


def test_explicit_paths_are_what_the_user_wrote(tmp_path):
    assert explicit_paths(load_config("paper")) == set()
    cfg = load_config("paper", ["idapbc.k_d=2", "sensing.noise={position_m = 0.001}"])
    assert explicit_paths(cfg) == {"idapbc.k_d", "sensing.noise.position_m"}
    f = tmp_path / "mine.toml"
    f.write_text('base = "paper"\n[rates]\nphysics_hz = 4000.0\n')
    cfg = load_config(f)
    assert explicit_paths(cfg) == {"rates.physics_hz"}
    cfg.sensing.wrench_source = "observer"                     # Python assignment counts
    assert is_explicit(cfg, "sensing.wrench_source")
    assert explicit_paths(cfg.model_copy(deep=True)) == explicit_paths(cfg)
    # a chain of files: both are the user's; the preset at the bottom is not
    g = tmp_path / "child.toml"
    g.write_text('base = "mine.toml"\n[idapbc]\nk_bar_T = 1.0\n')
    assert explicit_paths(load_config(g)) == {"rates.physics_hz", "idapbc.k_bar_T"}


def test_ceiling_runs_its_own_settings_unless_the_user_set_the_model():
    cases = ceiling.case_configs(load_config("paper"))
    for c in cases.values():
        assert c.rates.physics_hz == 4000.0 and c.sensing.wrench_source == "ft_sensor"
        np.testing.assert_array_equal(c.tracker.K_i_pos, [2.0, 2.0, 0.0])
    np.testing.assert_array_equal(np.diag(cases["big"].idapbc.N), [0.014, 0.014, 0.0274])
    cfg = load_config("paper", ["sensing.wrench_source=observer", "rates.physics_hz=8000"])
    for c in ceiling.case_configs(cfg).values():
        assert c.sensing.wrench_source == "observer" and c.rates.physics_hz == 8000.0
    notes = ceiling.SETTINGS.check(cfg)
    assert any("sensing.wrench_source = 'observer' (your setting)" in n for n in notes)
    # setting the experiment's own field works too, and both agreeing is fine
    cfg = load_config("paper", ["experiments.ceiling.wrench_source=observer"])
    assert ceiling.case_configs(cfg)["small"].sensing.wrench_source == "observer"
    cfg = load_config("paper", ["experiments.ceiling.wrench_source=observer",
                                "sensing.wrench_source=observer"])
    assert ceiling.SETTINGS.check(cfg) == []


def test_conflicts_and_per_case_entries_are_refused():
    cfg = load_config("paper", ["experiments.ceiling.physics_hz=4000",
                                "rates.physics_hz=8000"])
    with pytest.raises(ConfigError, match="disagree"):
        ceiling.case_configs(cfg)
    with pytest.raises(ConfigError, match=r"experiments\.hover_push\.N_small"):
        hover_push.case_configs(load_config("paper", ["idapbc.N=[0.01, 0.01, 0.02]"]))
    with pytest.raises(ConfigError, match=r"experiments\.ceiling\.N_small"):
        ceiling.case_configs(load_config("paper", ["idapbc.N=[0.01, 0.01, 0.02]"]))
    with pytest.raises(ConfigError, match="built-in physics"):
        hover_push.case_configs(load_config("paper", ["physics=mujoco"]))
    with pytest.raises(ConfigError, match="attitude_bias_rad"):
        estimation.experiment_config(load_config(
            "paper", ["sensing.noise.attitude_bias_rad=[0.01, 0, 0]"]))


def test_estimation_takes_the_users_noise_and_observer_model():
    cfg = load_config("paper", ["sensing.noise.position_m=0.004",
                                "sensing.observer.mass_error=0.1"])
    for v in estimation.VARIANTS:
        c = estimation.experiment_config(cfg, v)
        np.testing.assert_array_equal(c.sensing.noise.position_m, [0.004] * 3)
        np.testing.assert_array_equal(c.sensing.noise.attitude_rad, [0.002] * 3)  # its own
        assert c.sensing.observer.mass_error == 0.1
    c = estimation.experiment_config(load_config("paper"), "biased")
    np.testing.assert_array_equal(c.sensing.noise.attitude_bias_rad, [0.005, -0.005, 0.0])


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_every_experiment_declares_its_settings(name):
    """Each experiment says what it sets on the model (so the rules above apply to it), and
    every model entry it names exists."""
    from aphi.config.explicit import check_path

    s = REGISTRY[name].settings
    assert s is not None
    for m in s.model:
        check_path(m.path)
        check_path(f"experiments.{s.section}.{m.field}")
    for path, _ in s.per_case:
        check_path(path)
    for r in s.requires:
        check_path(r.path)
