"""The configuration as a user meets it: every entry documented, the template of ``aphi
config init`` (it loads as the preset, each line uncommented sets exactly that entry), the
full TOML dump, the hints for unknown keys, and the own-robot guide run as printed."""

from __future__ import annotations

import inspect
import re
import shlex
import typing
from pathlib import Path

import numpy as np
import pytest
from pydantic import BaseModel
from typer.testing import CliRunner

from aphi.cli import app
from aphi.config import ConfigError, load_config
from aphi.config.explicit import explicit_paths
from aphi.config.models import AphiConfig
from aphi.config.template import config_template, config_toml

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def _models(cls: type[BaseModel], path: str = ""):
    """(dotted path, model class) of every table, arrays of tables included."""
    yield path, cls
    for name, f in cls.model_fields.items():
        ann = f.annotation
        if typing.get_origin(ann) is list and typing.get_args(ann):
            ann = typing.get_args(ann)[0]
        if inspect.isclass(ann) and issubclass(ann, BaseModel):
            yield from _models(ann, f"{path}{name}.")


def test_every_entry_and_section_is_documented():
    """A parameter without a description fails here (the template, the docs and the hints
    are made from the descriptions)."""
    undocumented = [f"{path}{name}" for path, cls in _models(AphiConfig)
                    for name, f in cls.model_fields.items()
                    if not (f.description and f.description.strip())]
    assert undocumented == []
    assert [cls.__name__ for _, cls in _models(AphiConfig) if not cls.__doc__] == []


def _write(tmp_path: Path, text: str, name: str = "mine.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _dump(cfg: AphiConfig) -> dict:
    return cfg.model_dump(mode="json")


def test_the_template_loads_as_its_preset_and_sets_nothing(tmp_path):
    text = config_template("paper")
    cfg = load_config(_write(tmp_path, text))
    assert _dump(cfg) == _dump(load_config("paper"))
    assert explicit_paths(cfg) == set()
    assert 'base = "paper"' in text


def _uncomment_entries(text: str) -> str:
    """Every commented ``# key = value`` entry line made active, as a user would in an
    editor (arrays of tables, one entry each, stay as they are)."""
    out, in_array = [], False
    for line in text.splitlines():
        if re.match(r"# \[\[", line):
            in_array = True
        elif line.startswith("[") or line == "":
            in_array = False
        m = re.match(r"# ([A-Za-z_]\w*) = (.*)$", line)
        if m and not in_array and "(unset by default" not in line:
            line = f"{m.group(1)} = {m.group(2)}"
        out.append(line)
    return "\n".join(out) + "\n"


def test_every_commented_entry_is_valid_in_the_table_it_is_printed_under(tmp_path):
    """Uncomment every line: the file still loads, to the same values, and every leaf entry
    of the schema (but the unset ones and the arrays of tables) is now explicit: each line
    sat under its own table and printed its value in a form the loader reads back."""
    text = _uncomment_entries(config_template("paper"))
    cfg = load_config(_write(tmp_path, text))
    assert _dump(cfg) == _dump(load_config("paper"))
    every = explicit_paths(load_config(_write(tmp_path, config_toml(load_config("paper")),
                                              "full.toml")))
    arrays = {f"{path}{name}" for path, cls in _models(AphiConfig)
              for name, f in cls.model_fields.items()
              if typing.get_origin(f.annotation) is list and typing.get_args(f.annotation)
              and inspect.isclass(typing.get_args(f.annotation)[0])
              and issubclass(typing.get_args(f.annotation)[0], BaseModel)}
    assert explicit_paths(cfg) == every - arrays

    def leaves(model: BaseModel, path: str = "") -> set[str]:
        out: set[str] = set()
        for name in type(model).model_fields:
            v = getattr(model, name)
            if isinstance(v, BaseModel):
                out |= leaves(v, f"{path}{name}.")
            elif v is not None and f"{path}{name}" not in arrays:
                out.add(f"{path}{name}")
        return out

    assert explicit_paths(cfg) == leaves(load_config("paper"))


@pytest.mark.parametrize("line, edited, path, value", [
    ("d_s_body_m = [0.0, 0.0, -0.05]", "d_s_body_m = [0.01, 0.0, -0.07]",
     "vehicle.tool.d_s_body_m", [0.01, 0.0, -0.07]),
    ("enabled = false", "enabled = true", "vehicle.rotors.telemetry.enabled", True),
    ("capacity_J = 0.5", "capacity_J = 0.8", "idapbc.tank.capacity_J", 0.8),
    ("z_m = -2.0", "z_m = -2.5", "experiments.ceiling.surface.z_m", -2.5),
])
def test_one_uncommented_line_sets_exactly_that_entry(tmp_path, line, edited, path, value):
    text = config_template("paper")
    table = path.rsplit(".", 1)[0]
    block_start = text.index(f"\n[{table}]\n")
    block_end = text.find("\n[", block_start + 1)
    block = text[block_start:block_end]
    assert f"# {line}\n" in block
    new = block.replace(f"# {line}\n", f"{edited}\n", 1)
    cfg = load_config(_write(tmp_path, text[:block_start] + new + text[block_end:]))
    assert explicit_paths(cfg) == {path}
    node = cfg
    for part in path.split("."):
        node = getattr(node, part)
    assert np.array_equal(np.asarray(node), np.asarray(value))


def test_overrides_are_written_active_and_validated(tmp_path):
    text = config_template("paper", ["vehicle.m=1.2", "vehicle.M_qr=[0.012, 0.012, 0.021]"])
    assert "\nm = 1.2\n" in text and "\nM_qr = [0.012, 0.012, 0.021]\n" in text
    cfg = load_config(_write(tmp_path, text))
    assert explicit_paths(cfg) == {"vehicle.m", "vehicle.M_qr"}
    assert cfg.vehicle.m == 1.2
    with pytest.raises(ConfigError, match=r"vehicle\.m"):
        config_template("paper", ["vehicle.m=-1"])
    with pytest.raises(ConfigError, match="unknown preset"):
        config_template("nope")


def test_the_preset_reasons_reach_the_template():
    text = config_template("paper")
    # the preset's comment beside K_bar_R says why it chose the value
    i = text.index("# K_bar_R = ")
    assert "zeta 0.59" in text[text.rindex("\n\n", 0, i):i]


def test_the_full_dump_loads_back_equal(tmp_path):
    for name, sets in (("paper", []), ("paper", ["vehicle.rotors.enabled=true",
                                                   "sensing.ft_faults=[{kind='nan', "
                                                   "start_s=1.0, duration_s=0.5}]"])):
        cfg = load_config(name, sets)
        back = load_config(_write(tmp_path, config_toml(cfg)))
        assert _dump(back) == _dump(cfg)


@pytest.mark.parametrize("text, hint", [
    ('base = "paper"\n[vehicle.tool]\nd_l_body_m = [0.1, 0, 0]\n',
     "d_l_body_m is derived from the entries"),
    ('base = "paper"\n[vehicle.tool]\nd_l_body_m = [0.1, 0, 0]\n', "d_l_sensor_m"),
    ('base = "paper"\n[idapbc]\nK_barR = [1, 1, 1]\n', "did you mean K_bar_R"),
    ('base = "paper"\n[[experiments.hover_push.push]]\nforce_world = [0, 0, 1]\n',
     "did you mean force_world_N"),
    ('base = "paper"\n[sensing.ft_pipline]\nlowpass_order = 2\n', "did you mean ft_pipeline"),
])
def test_unknown_keys_are_refused_with_the_closest_names(tmp_path, text, hint):
    with pytest.raises(ConfigError) as exc:
        load_config(_write(tmp_path, text))
    assert "unknown key" in str(exc.value) and hint in str(exc.value)


def test_unknown_set_keys_are_refused_with_the_closest_names():
    res = runner.invoke(app, ["config", "show", "--set", "vehicle.tool.d_s_body=[0,0,1]"])
    assert res.exit_code == 2 and "did you mean d_s_body_m" in res.output


def test_config_init_writes_a_new_file_and_never_replaces_one(tmp_path):
    f = tmp_path / "robot.toml"
    res = runner.invoke(app, ["config", "init", str(f), "--set", "vehicle.m=1.3"])
    assert res.exit_code == 0, res.output
    assert load_config(f).vehicle.m == 1.3
    f.write_text("# my notes\n")
    res = runner.invoke(app, ["config", "init", str(f)])
    assert res.exit_code == 2 and "never replaces" in res.output
    assert f.read_text() == "# my notes\n"
    res = runner.invoke(app, ["config", "init", str(tmp_path / "robot.txt")])
    assert res.exit_code == 2 and ".toml" in res.output
    res = runner.invoke(app, ["config", "init", str(tmp_path / "no" / "robot.toml")])
    assert res.exit_code == 2 and "does not exist" in res.output
    res = runner.invoke(app, ["config", "init", str(tmp_path / "b.toml"), "--from", "nope"])
    assert res.exit_code == 2 and "unknown preset" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.toml"]


def test_version_and_flag_help():
    from importlib.metadata import version

    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.strip() == f"aphi {version('aphi')}"
    for cmd in ([], ["run"], ["reproduce"], ["sweep"], ["export"], ["config", "init"],
                ["config", "show"], ["config", "check"]):
        res = runner.invoke(app, [*cmd, "--help"])
        assert res.exit_code == 0 and "<bool>" not in res.output, cmd
    res = runner.invoke(app, ["run", "--help"])
    import re

    from aphi.experiments import REGISTRY

    # (the help is wrapped to the terminal: a name may break after its hyphen)
    text = re.sub(r"-\s+", "-", res.output)
    assert all(name in text for name in REGISTRY)
    assert "runs/EXPERIMENT" in res.output


def _blocks(markdown: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", markdown, re.S)


def test_the_own_robot_guide_runs_as_printed(tmp_path, monkeypatch, capsys):
    """The guide's shell lines (``aphi ...``) and its Python blocks, verbatim, in a fresh
    folder: the template is made, checked, loaded, and the controller holds the hover
    thrust of the vehicle described (``m g``), through the classes and through the kernels on
    the records (which give the classes' input bit for bit away from hover too)."""
    text = (ROOT / "docs" / "own-robot.md").read_text()
    shell, python = _blocks(text, "bash"), _blocks(text, "python")
    assert shell and python
    monkeypatch.chdir(tmp_path)
    for block in shell:
        for line in block.strip().splitlines():
            argv = shlex.split(line)
            assert argv[0] == "aphi", line
            res = runner.invoke(app, argv[1:])
            assert res.exit_code == 0, (line, res.output)
    cfg = load_config(tmp_path / "my_robot.toml")
    assert cfg.vehicle.m != load_config("paper").vehicle.m        # the guide's own vehicle
    assert len(python) == 2                  # the loop with the classes, then with the kernels
    env: dict = {}
    exec(compile(python[0], "own-robot.md", "exec"), env)
    out = capsys.readouterr().out
    thrust = float(re.search(r"thrust ([\d.]+) N", out).group(1))
    assert thrust == pytest.approx(cfg.vehicle.m * cfg.vehicle.g, rel=1e-3)
    # the real-time path: the kernels on the records give the classes' input, bit for bit
    exec(compile(python[1], "own-robot.md", "exec"), {})
    out = capsys.readouterr().out
    rt = float(re.search(r"real-time thrust ([\d.]+) N", out).group(1))
    assert rt == pytest.approx(cfg.vehicle.m * cfg.vehicle.g, rel=1e-3)
    env2: dict = {}
    exec(compile(python[1], "own-robot.md", "exec"), env2)
    capsys.readouterr()
    q = np.array([0.1, -0.2, -1.1, 0.05, -0.04, 0.3])
    q_dot, w = np.r_[0.1, -0.2, 0.05, 0.02, -0.01, 0.03], np.r_[0.3, 0.1, -0.5, 0.01, 0, 0]
    p_d, v_d = np.r_[0.0, 0.0, -1.0], np.r_[0.1, 0.0, 0.0]
    u_cls = env["ctrl"].input(q, q_dot, w, *env["tracker"].command(q, q_dot, p_d, v_d))
    assert env2["rt_step"](q, q_dot, w, p_d, v_d)
    np.testing.assert_array_equal(env2["u"], u_cls)


def test_config_check_push_speeds_balance_the_push_statically():
    """The rotor speeds the check reports for the hover-push's push hold the vehicle: their
    thrusts, placed at the rotors' positions by hand (plus layout, thrust along -z_B), carry
    the weight plus the push and cancel the push's moment about the centre of mass."""
    from aphi.config.check import push_rotor_speeds

    cfg = load_config("paper", ["vehicle.rotors.enabled=true"])
    speeds = push_rotor_speeds(cfg)
    assert speeds.shape == (1, 4) and np.all(speeds > 0)
    r, d = cfg.vehicle.rotors, cfg.vehicle.rotors.arm_m
    f = r.c_f * speeds[0] ** 2                                 # rotor thrusts (N)
    pos = np.array([[d, 0, 0], [0, d, 0], [-d, 0, 0], [0, -d, 0]])   # front, right, back, left
    push = cfg.experiments.hover_push.push[0].force_world_N
    tip = cfg.vehicle.tool.d_s_body_m + cfg.vehicle.tool.R_sensor_to_body @ \
        cfg.vehicle.tool.d_l_sensor_m
    moment = sum(np.cross(p, [0, 0, -fi]) for p, fi in zip(pos, f, strict=True))
    drag = r.c_t * speeds[0] ** 2 * np.array([1, -1, 1, -1])
    assert f.sum() == pytest.approx(cfg.vehicle.m * cfg.vehicle.g + push[2], rel=1e-12)
    np.testing.assert_allclose(moment[:2] + np.cross(tip, push)[:2], 0, atol=1e-12)
    assert drag.sum() + np.cross(tip, push)[2] == pytest.approx(0, abs=1e-12)


def test_config_check_says_what_to_change():
    res = runner.invoke(app, ["config", "check", "--set", "idapbc.k_d=50"])
    assert res.exit_code == 2
    assert "to fix: lower idapbc.k_d below 7.299" in res.output
    res = runner.invoke(app, ["config", "check", "--stack", "realistic", "--set",
                              "experiments.hover_push.push=[{profile='step', "
                              "force_world_N=[0, 0, 40.0]}]"])
    assert res.exit_code == 2 and "peak push inside the rotors' speed range" in res.output
    res = runner.invoke(app, ["config", "check", "--set",
                              "sensing.noise.attitude_rad=[0.01, 0.01, 0.01]"])
    assert res.exit_code == 0 and "K_p eta_N = [0.02, 0.02, 0.01] N m" in res.output
    # m_d does not follow m: said, with the fix, without failing a deliberate reshaping
    res = runner.invoke(app, ["config", "check", "--set", "vehicle.m=1.32"])
    assert res.exit_code == 0, res.output
    assert "info: apparent mass m_d equals" in res.output
    assert "set idapbc.m_d = 1.32" in res.output
