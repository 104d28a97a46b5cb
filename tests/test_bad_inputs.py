"""Bad input, end to end: every case of these tables gets a clear message naming what is
wrong and the documented exit code (2: bad input, checked before any work; 1: the work ran
and failed; 130: interrupted), never a traceback, a silent wrong result, lost data or a hang.

The tables cover the command line, config files and ``--set``, sweep specs, output folders,
the Python API (signals) and interrupted runs and resumes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from aphi import (
    ConfigError,
    FtPipeline,
    FtSensor,
    IdaPbc,
    MomentumObserver,
    PositionTracker,
    SingularAttitudeError,
    WrenchObserver,
    load_config,
)
from aphi.cli import app
from aphi.cli import common as cli_module
from aphi.control.robustness import (
    closed_loop_torque_noise,
    damping_injection_disturbance,
    wrench_compensation_disturbance,
)
from aphi.sensing.imu_mocap import ImuModel, MocapModel
from aphi.sim import Scenario, simulate
from conftest import immutable_folder

runner = CliRunner()

SHORT_SWEEP = """name = "tiny"
scenario = "hover"
duration_s = 0.2
chunk_size = 1
log_every = 20
metrics = ["rms_position_error_m"]
[[param]]
key = "idapbc.k_bar_T"
values = [0.0, 1.0]
"""


@pytest.fixture(autouse=True)
def wide_console(monkeypatch):
    """Messages on one line, so that the expected words are not split by wrapping."""
    monkeypatch.setattr(cli_module.console, "width", 400)
    monkeypatch.setattr(cli_module.out_console, "width", 400)


def _files(tmp: Path) -> dict[str, Path]:
    """Inputs the cases refer to as {name}."""
    (tmp / "notutf8.toml").write_bytes(b'base = "paper"\n# caf\xe9 \xff\n')
    (tmp / "badtoml.toml").write_text("[idapbc\nk_d = 1\n")
    (tmp / "unknown_key.toml").write_text('base = "paper"\n[idapbc]\nkd = 1.0\n')
    (tmp / "wrong_type.toml").write_text('base = "paper"\n[idapbc]\nk_d = "fast"\n')
    (tmp / "loop_a.toml").write_text('base = "loop_b.toml"\n')
    (tmp / "loop_b.toml").write_text('base = "loop_a.toml"\n')
    (tmp / "base_missing.toml").write_text('base = "nowhere.toml"\n')
    (tmp / "base_number.toml").write_text("base = 3\n")
    (tmp / "negative_mass.toml").write_text('base = "paper"\n[vehicle]\nm = -1.49\n')
    (tmp / "section_value.toml").write_text('base = "paper"\nidapbc = 3\n')
    (tmp / "adir").mkdir()
    (tmp / "afile").write_text("")
    (tmp / "foreign").mkdir()
    (tmp / "foreign" / "thesis.tex").write_text("precious")
    return {"tmp": tmp}


def _spec(tmp: Path, name: str, text: str) -> str:
    p = tmp / f"{name}.toml"
    p.write_text(text)
    return str(p)


def _sweep_specs(tmp: Path) -> None:
    s = SHORT_SWEEP
    cases = {
        "dup_keys": s + '[[param]]\nkey = "idapbc.k_bar_T"\nvalues = [2.0]\n',
        "unknown_param": s.replace('key = "idapbc.k_bar_T"', 'key = "idapbc.kbarT"'),
        "unknown_override": s.replace('scenario = "hover"',
                                      'scenario = "hover"\noverrides = ["idapbc.kd=1"]'),
        "bad_override_value": s.replace('scenario = "hover"',
                                        'scenario = "hover"\noverrides = ["idapbc.k_d=-1"]'),
        "override_no_eq": s.replace('scenario = "hover"',
                                    'scenario = "hover"\noverrides = ["idapbc.k_d"]'),
        "override_is_param": s.replace('scenario = "hover"',
                                       'scenario = "hover"\noverrides = ["idapbc.k_bar_T=1"]'),
        "mixed_types": s.replace("values = [0.0, 1.0]", 'values = [0.0, "one"]'),
        "high_inf": s.replace("values = [0.0, 1.0]", "low = 0.0\nhigh = inf").replace(
            'scenario = "hover"', 'scenario = "hover"\nsampling = "lhs"\nn_samples = 4'),
        "low_above_high": s.replace("values = [0.0, 1.0]", "low = 2.0\nhigh = 1.0").replace(
            'scenario = "hover"', 'scenario = "hover"\nsampling = "random"\nn_samples = 4'),
        "log_nonpositive": s.replace("values = [0.0, 1.0]", "low = 0.0\nhigh = 1.0\nlog = true"
                                     ).replace('scenario = "hover"', 'scenario = "hover"\n'
                                               'sampling = "random"\nn_samples = 4'),
        "values_empty": s.replace("values = [0.0, 1.0]", "values = []"),
        "values_repeat": s.replace("values = [0.0, 1.0]", "values = [1.0, 1.0]"),
        "values_table": s.replace("values = [0.0, 1.0]", "values = [{a = 1}]"),
        "values_and_range": s.replace("values = [0.0, 1.0]",
                                      "values = [0.0, 1.0]\nlow = 0.0\nhigh = 1.0"),
        "grid_without_values": s.replace("values = [0.0, 1.0]", "low = 0.0\nhigh = 1.0"),
        "random_without_n": s.replace('scenario = "hover"',
                                      'scenario = "hover"\nsampling = "random"'),
        "repeats_zero": s.replace('scenario = "hover"', 'scenario = "hover"\nrepeats = 0'),
        "chunk_zero": s.replace("chunk_size = 1", "chunk_size = 0"),
        "log_every_zero": s.replace("log_every = 20", "log_every = 0"),
        "duration_negative": s.replace("duration_s = 0.2", "duration_s = -1.0"),
        "duration_nan": s.replace("duration_s = 0.2", "duration_s = nan"),
        "seed_negative": s.replace('scenario = "hover"', 'scenario = "hover"\nseed = -1'),
        "param_seed": s.replace('key = "idapbc.k_bar_T"', 'key = "seed"'),
        "param_section": s.replace('key = "idapbc.k_bar_T"', 'key = "idapbc.k_d.x"'),
        "no_name": s.replace('name = "tiny"\n', ""),
        "no_metrics": s.replace('metrics = ["rms_position_error_m"]\n', ""),
        "unknown_metric": s.replace('"rms_position_error_m"', '"magic"'),
        "repeated_metric": s.replace('"rms_position_error_m"',
                                     '"rms_position_error_m", "rms_position_error_m"'),
        "unknown_scenario": s.replace('scenario = "hover"', 'scenario = "ceiling"'),
        "no_param": s[: s.index("[[param]]")],
        "unknown_top_key": s.replace('name = "tiny"', 'name = "tiny"\ncolour = "blue"'),
        "base_missing": s.replace('scenario = "hover"', 'scenario = "hover"\nbase = "no.toml"'),
        "base_invalid": s.replace('scenario = "hover"',
                                  'scenario = "hover"\nbase = "unknown_key.toml"'),
        "all_invalid": s.replace('key = "idapbc.k_bar_T"', 'key = "idapbc.m_d"').replace(
            "values = [0.0, 1.0]", "values = [-1.0, -2.0]"),
        "huge_log": s.replace("duration_s = 0.2", "duration_s = 1e9").replace(
            "log_every = 20", "log_every = 1"),
        "grid_too_big": s.replace('scenario = "hover"', 'scenario = "hover"\nrepeats = 100000'
                                  ).replace("values = [0.0, 1.0]",
                                            f"values = {[float(v) for v in range(101)]}"),
        "bad_toml": "name = \n",
        "ok": s,
    }
    for name, text in cases.items():
        _spec(tmp, f"sweep_{name}", text)
    (tmp / "sweep_notutf8.toml").write_bytes(s.encode() + b"# \xff\n")


R = "run"
HP = ["run", "hover-push", "--out", "{tmp}/hp"]

CLI_CASES: list[tuple[str, list[str], int, list[str]]] = [
    # experiments, stacks, commands
    ("unknown experiment", [R, "fly", "--out", "{tmp}/x"], 2, ["unknown experiment 'fly'",
                                                               "hover-push"]),
    ("unknown stack", [*HP, "--stack", "fancy"], 2, ["--stack", "ideal, realistic"]),
    ("stack against a setting", [*HP, "--stack", "realistic", "--set",
                                 "sensing.state_source=true"], 2,
     ["realistic stack sets sensing.state_source = 'estimated'", "you set it to 'true'"]),
    ("unknown preset", [*HP, "--config", "papr"], 2, ["unknown preset 'papr'"]),
    ("config file missing", [*HP, "--config", "{tmp}/none.toml"], 2, ["not found"]),
    ("config is a folder", [*HP, "--config", "{tmp}/adir"], 2, ["is a folder"]),
    ("config not UTF-8", [*HP, "--config", "{tmp}/notutf8.toml"], 2, ["not UTF-8"]),
    ("config not TOML", [*HP, "--config", "{tmp}/badtoml.toml"], 2, ["not valid TOML"]),
    ("config unknown key", [*HP, "--config", "{tmp}/unknown_key.toml"], 2,
     ["idapbc.kd: unknown key"]),
    ("config wrong type", [*HP, "--config", "{tmp}/wrong_type.toml"], 2,
     ["idapbc.k_d", "valid number"]),
    ("config base loop", [*HP, "--config", "{tmp}/loop_a.toml"], 2, ["base chain loops"]),
    ("config base missing", [*HP, "--config", "{tmp}/base_missing.toml"], 2,
     ["nowhere.toml", "not found"]),
    ("config base not a name", [*HP, "--config", "{tmp}/base_number.toml"], 2,
     ["base must be a preset name or a TOML path"]),
    ("config negative mass", [*HP, "--config", "{tmp}/negative_mass.toml"], 2,
     ["vehicle.m", "greater than 0"]),
    ("config section as value", [*HP, "--config", "{tmp}/section_value.toml"], 2,
     ["idapbc"]),
    # --set
    ("set without =", [*HP, "--set", "idapbc.k_d"], 2, ["must look like key=value"]),
    ("set empty key", [*HP, "--set", "=1"], 2, ["empty key"]),
    ("set empty part", [*HP, "--set", "idapbc..k_d=1"], 2, ["empty key"]),
    ("set no value", [*HP, "--set", "idapbc.k_d="], 2, ["has no value"]),
    ("set unknown key", [*HP, "--set", "idapbc.kd=1"], 2, ["idapbc.kd: unknown key"]),
    ("set unknown section", [*HP, "--set", "controller.k_d=1"], 2, ["controller: unknown key"]),
    ("set into a value", [*HP, "--set", "idapbc.k_d.x=1"], 2, ["'idapbc.k_d' is a value"]),
    ("set a section to a value", [*HP, "--set", "idapbc=1"], 2, ["idapbc"]),
    ("set text for a number", [*HP, "--set", "idapbc.k_d=fast"], 2, ["idapbc.k_d"]),
    ("set NaN", [*HP, "--set", "idapbc.k_d=nan"], 2, ["idapbc.k_d", "finite number"]),
    ("set inf", [*HP, "--set", "vehicle.m=inf"], 2, ["vehicle.m", "finite number"]),
    ("set NaN in a bounded field", [*HP, "--set", "tracker.tilt_limit_rad=nan"], 2,
     ["tracker.tilt_limit_rad", "finite number"]),
    ("feed-forward time constant out of range",
     [*HP, "--set", "tracker.contact_torque_feedforward_time_constant_s=[0.1, 0.1, 11]"], 2,
     ["contact_torque_feedforward_time_constant_s", "at most 10 s"]),
    ("feed-forward time constant negative",
     [*HP, "--set", "tracker.contact_torque_feedforward_time_constant_s=[0.1, -0.1, 0]"], 2,
     ["contact_torque_feedforward_time_constant_s", ">= 0"]),
    ("set out of range", [*HP, "--set", "tracker.tilt_limit_rad=2.0"], 2,
     ["tracker.tilt_limit_rad", "less than"]),
    ("set vector too short", [*HP, "--set", "tracker.K_p_pos=[1, 2]"], 2,
     ["tracker.K_p_pos", "expected 3 numbers"]),
    ("set vector NaN", [*HP, "--set", "tracker.K_p_pos=[1, nan, 2]"], 2,
     ["tracker.K_p_pos", "non-finite"]),
    ("set negative gain", [*HP, "--set", "tracker.K_p_pos=[1, -2, 2]"], 2,
     ["K_p_pos must be >= 0"]),
    ("set non-SPD N", [*HP, "--set", "idapbc.N=[0.01, -0.01, 0.02]"], 2,
     ["idapbc.N", "positive definite"]),
    ("schedule non-SPD N_contact", [*HP, "--set", "idapbc.schedule.mode=contact", "--set",
                                    "idapbc.schedule.N_contact=[0.01, -0.01, 0.02]"], 2,
     ["idapbc.schedule.N_contact", "positive definite"]),
    ("schedule without N_contact", [*HP, "--set", "idapbc.schedule.mode=contact"], 2,
     ["idapbc.schedule", "needs N_contact"]),
    ("schedule negative threshold", [*HP, "--set", "idapbc.schedule.contact_off_N=-1"], 2,
     ["idapbc.schedule.contact_off_N", "greater than or equal to 0"]),
    ("schedule inverted hysteresis", [*HP, "--set", "idapbc.schedule.contact_off_N=2"], 2,
     ["contact_off_N (2) must be below contact_on_N"]),
    ("schedule Remark 1 at contact", [*HP, "--set", "idapbc.schedule.mode=contact", "--set",
                                      "idapbc.schedule.N_contact=[0.5, 0.5, 0.5]"], 2,
     ["Remark 1 fails at the contact gains"]),
    ("fault unknown kind", [*HP, "--set",
                            'sensing.ft_faults=[{kind="melt", start_s=1, duration_s=1}]'], 2,
     ["sensing.ft_faults.0.kind", "stuck"]),
    ("fault zero duration", [*HP, "--set",
                             'sensing.ft_faults=[{kind="nan", start_s=1, duration_s=0}]'], 2,
     ["sensing.ft_faults.0.duration_s", "greater than 0"]),
    ("rotor fault index", [*HP, "--set", "vehicle.rotors.enabled=true", "--set",
                           "vehicle.rotors.faults=[{rotor=4, start_s=1, duration_s=1}]"], 2,
     ["vehicle.rotors.faults.0.rotor", "less than or equal to 3"]),
    ("rotor fault without rotors", [*HP, "--set",
                                    "vehicle.rotors.faults=[{rotor=0, start_s=1, duration_s=1}]"],
     2, ["vehicle.rotors.faults need the rotor model"]),
    ("fallback negative timeout", [*HP, "--set", "sensing.ft_fallback.timeout_s=-0.1"], 2,
     ["sensing.ft_fallback.timeout_s", "greater than 0"]),
    ("tank zero capacity", [*HP, "--set", "idapbc.tank.capacity_J=0"], 2,
     ["idapbc.tank.capacity_J", "greater than 0"]),
    ("tank negative capacity", ["run", "variable-impedance", "--out", "{tmp}/x", "--set",
                                "experiments.variable_impedance.tank.capacity_J=-1"], 2,
     ["experiments.variable_impedance.tank.capacity_J", "greater than 0"]),
    ("set non-symmetric K_p", [*HP, "--set", "idapbc.K_p=[[1,1,0],[0,1,0],[0,0,1]]"], 2,
     ["idapbc.K_p", "symmetric"]),
    ("set non-PD K_bar_R", [*HP, "--set", "idapbc.K_bar_R=[0.1, 0.1, -0.1]"], 2,
     ["K_bar_R must be positive definite"]),
    ("set matrix shape", [*HP, "--set", "idapbc.N=[[1, 2], [3, 4]]"], 2,
     ["idapbc.N", "3x3"]),
    ("set rates not a multiple", [*HP, "--set", "rates.physics_hz=1500"], 2,
     ["integer multiple"]),
    ("set rate zero", [*HP, "--set", "rates.control_hz=0"], 2,
     ["rates.control_hz", "greater than 0"]),
    ("set sensor rate", [*HP, "--set", "sensing.wrench_source=ft_sensor",
                         "--set", "sensing.ft_sensor.rate_hz=3000"], 2,
     ["sensing.ft_sensor.rate_hz"]),
    ("set filter above Nyquist", [*HP, "--set", "sensing.wrench_source=ft_sensor",
                                  "--set", "sensing.ft_pipeline.lowpass_cutoff_hz=600"], 2,
     ["Nyquist"]),
    ("set unknown wrench source", [*HP, "--set", "sensing.wrench_source=magic"], 2,
     ["sensing.wrench_source"]),
    ("set reversed dropout window", [*HP, "--set", "sensing.mocap.dropout_windows_s=[[2, 1]]"],
     2, ["each window must be [t0, t1] with t1 > t0, got [2.0, 1.0]"]),
    ("set estimated state without noise",
     [*HP, "--set", "sensing.state_source=estimated", "--set", "sensing.mocap.position_std_m=0"],
     2, ["mocap.position_std_m must be > 0"]),
    ("set mocap faster than control",
     [*HP, "--set", "sensing.state_source=estimated", "--set", "sensing.mocap.rate_hz=2000"],
     2, ["sensing.mocap.rate_hz"]),
    ("set rotor range", [*HP, "--set", "vehicle.rotors.omega_min_radps=2000"], 2,
     ["omega_min_radps must be below omega_max_radps"]),
    ("set spin", [*HP, "--set", "vehicle.rotors.spin_first=2"], 2, ["spin_first"]),
    ("set tool not a rotation", [*HP, "--set",
                                 "vehicle.tool.R_sensor_to_body=[[1,0,0],[0,1,0],[0,0,2]]"],
     2, ["R_sensor_to_body must be a rotation matrix"]),
    ("set push table unsorted",
     [*HP, "--set", "experiments.hover_push.push=[{profile='table', "
      "table=[[0.5,0,0,1,0,0,0],[0.1,0,0,0,0,0,0]]}]"], 2,
     ["table times must be strictly increasing"]),
    ("set push without duration",
     [*HP, "--set", "experiments.hover_push.push=[{profile='pulse', duration_s=0}]"], 2,
     ["duration_s must be > 0"]),
    ("set push point", [*HP, "--set", "experiments.hover_push.push=[{point='nose'}]"], 2,
     ["experiments.hover_push.push.0.point"]),
    ("set estimation sequence too long",
     ["run", "estimation", "--out", "{tmp}/e", "--set", "experiments.estimation.duration_s=5"],
     2, ["push sequence ends"]),
    ("set estimation no quiet hover",
     ["run", "estimation", "--out", "{tmp}/e", "--set", "experiments.estimation.first_push_s=0.5"],
     2, ["quiet hover"]),
    ("set ceiling margin", ["run", "ceiling", "--out", "{tmp}/c", "--set",
                            "experiments.ceiling.margin_m=2.0"], 2, ["margin_m"]),
    ("set ceiling table", ["run", "ceiling", "--out", "{tmp}/c", "--set",
                           "experiments.ceiling.surface.table=[[0, -2], [0, -2.1]]"], 2,
     ["x must be strictly increasing"]),
    ("set seed negative", [*HP, "--set", "seed=-1"], 2, ["seed"]),
    ("set huge duration", [*HP, "--set", "experiments.hover_push.duration_s=1e9"], 2,
     ["GiB", "shorten the run"]),
    # actuators and their compensation
    ("compensation without rotors", [*HP, "--set", "actuator_compensation.method=inverse_model"],
     2, ["actuator_compensation.method = 'inverse_model' needs the rotor model"]),
    ("telemetry feedback without telemetry",
     [*HP, "--stack", "realistic", "--set", "actuator_compensation.method=rotor_speed_feedback",
      "--set", "actuator_compensation.rotor_speed_source=telemetry"], 2,
     ["rotor_speed_source = 'telemetry' needs vehicle.rotors.telemetry.enabled"]),
    ("telemetry rate", [*HP, "--stack", "realistic", "--set",
                        "vehicle.rotors.telemetry.enabled=true", "--set",
                        "vehicle.rotors.telemetry.rate_hz=300"], 2,
     ["vehicle.rotors.telemetry.rate_hz (300) must divide rates.control_hz"]),
    ("zero motor time constant", [*HP, "--set", "vehicle.rotors.tau_motor_s=0"], 2,
     ["vehicle.rotors.tau_motor_s", "greater than 0"]),
    ("negative spin-down constant", [*HP, "--set", "vehicle.rotors.tau_motor_down_s=-0.01"], 2,
     ["vehicle.rotors.tau_motor_down_s"]),
    ("zero controller time constant", [*HP, "--set", "actuator_compensation.tau_up_s=0"], 2,
     ["actuator_compensation.tau_up_s", "greater than 0"]),
    ("negative feedback gain", [*HP, "--set", "actuator_compensation.feedback_gain_per_s=-1"],
     2, ["actuator_compensation.feedback_gain_per_s"]),
    ("unknown compensation", [*HP, "--set", "actuator_compensation.method=magic"], 2,
     ["actuator_compensation.method"]),
    ("compensation scan entry", [*HP, "--set",
                                 "experiments.hover_push.compensation_scan=['lead']"], 2,
     ["experiments.hover_push.compensation_scan.0"]),
    # experiments and the user's settings
    ("conflicting settings", ["run", "ceiling", "--out", "{tmp}/c",
                              "--set", "sensing.wrench_source=observer",
                              "--set", "experiments.ceiling.wrench_source=ft_sensor"], 2,
     ["disagree", "sensing.wrench_source", "experiments.ceiling.wrench_source"]),
    ("per-case N", [*HP, "--set", "idapbc.N=[0.01, 0.01, 0.02]"], 2,
     ["idapbc.N", "experiments.hover_push.N_small"]),
    ("per-case N in reproduce", ["reproduce", "--out", "{tmp}/r",
                                 "--set", "idapbc.N=[0.01, 0.01, 0.02]"], 2,
     ["idapbc.N", "per case"]),
    ("hover-push on MuJoCo", [*HP, "--set", "physics=mujoco"], 2, ["built-in physics only"]),
    ("MuJoCo sensor rate", ["run", "ceiling", "--out", "{tmp}/c", "--set", "physics=mujoco",
                            "--set", "sensing.ft_sensor.rate_hz=2000"], 2,
     ["MuJoCo backend reads the F/T sensor at the control rate"]),
    ("robustness on the estimate", ["run", "robustness", "--out", "{tmp}/rb", "--stack",
                                    "realistic"], 2, ["state_source", "true state"]),
    ("robustness owned noise", ["run", "robustness", "--out", "{tmp}/rb", "--set",
                                "sensing.noise.wrench=[1, 1, 1, 0, 0, 0]"], 2,
     ["sensing.noise.wrench", "md_wrench_noise"]),
    ("estimation per-case bias", ["run", "estimation", "--out", "{tmp}/e", "--set",
                                  "sensing.noise.attitude_bias_rad=[0.01, 0, 0]"], 2,
     ["attitude_bias_rad", "biased variant"]),
    # output folders
    ("out is a file", ["run", "hover-push", "--out", "{tmp}/afile"], 2, ["is a file"]),
    ("out is foreign", ["run", "hover-push", "--out", "{tmp}/foreign"], 2,
     ["not empty", "thesis.tex"]),
    ("reproduce out is foreign", ["reproduce", "--out", "{tmp}/foreign"], 2, ["not empty"]),
    ("reproduce out is a file", ["reproduce", "--out", "{tmp}/afile"], 2, ["is a file"]),
    ("out under a file", ["run", "hover-push", "--out", "{tmp}/afile/run"], 2,
     ["cannot create"]),
    # sweeps
    ("sweep spec missing", ["sweep", "{tmp}/none.toml"], 2, ["sweep spec not found"]),
    ("sweep spec folder", ["sweep", "{tmp}/adir"], 2, ["is a folder"]),
    ("sweep spec not UTF-8", ["sweep", "{tmp}/sweep_notutf8.toml"], 2, ["not UTF-8"]),
    ("sweep spec not TOML", ["sweep", "{tmp}/sweep_bad_toml.toml"], 2, ["not valid TOML"]),
    ("sweep duplicate keys", ["sweep", "{tmp}/sweep_dup_keys.toml"], 2,
     ["param keys repeat", "idapbc.k_bar_T"]),
    ("sweep unknown param", ["sweep", "{tmp}/sweep_unknown_param.toml"], 2,
     ["idapbc has no 'kbarT'", "k_bar_T"]),
    ("sweep unknown override", ["sweep", "{tmp}/sweep_unknown_override.toml"], 2,
     ["overrides", "idapbc has no 'kd'"]),
    ("sweep bad override value", ["sweep", "{tmp}/sweep_bad_override_value.toml"], 2,
     ["base", "idapbc.k_d", "greater than 0"]),
    ("sweep override without =", ["sweep", "{tmp}/sweep_override_no_eq.toml"], 2,
     ["key=value"]),
    ("sweep override is a param", ["sweep", "{tmp}/sweep_override_is_param.toml"], 2,
     ["also a swept param"]),
    ("sweep mixed types", ["sweep", "{tmp}/sweep_mixed_types.toml"], 2,
     ["values mix numbers and strings"]),
    ("sweep high inf", ["sweep", "{tmp}/sweep_high_inf.toml"], 2, ["high", "finite"]),
    ("sweep low above high", ["sweep", "{tmp}/sweep_low_above_high.toml"], 2,
     ["high must be > low"]),
    ("sweep log needs low > 0", ["sweep", "{tmp}/sweep_log_nonpositive.toml"], 2,
     ["log sampling needs low > 0"]),
    ("sweep values empty", ["sweep", "{tmp}/sweep_values_empty.toml"], 2, ["values is empty"]),
    ("sweep values repeat", ["sweep", "{tmp}/sweep_values_repeat.toml"], 2, ["values repeat"]),
    ("sweep table values", ["sweep", "{tmp}/sweep_values_table.toml"], 2,
     ["values must be numbers, strings, booleans or lists"]),
    ("sweep values and range", ["sweep", "{tmp}/sweep_values_and_range.toml"], 2,
     ["not both"]),
    ("sweep grid needs values", ["sweep", "{tmp}/sweep_grid_without_values.toml"], 2,
     ["grid sampling needs values"]),
    ("sweep random needs n", ["sweep", "{tmp}/sweep_random_without_n.toml"], 2,
     ["n_samples >= 1"]),
    ("sweep repeats zero", ["sweep", "{tmp}/sweep_repeats_zero.toml"], 2, ["repeats"]),
    ("sweep chunk zero", ["sweep", "{tmp}/sweep_chunk_zero.toml"], 2, ["chunk_size"]),
    ("sweep log_every zero", ["sweep", "{tmp}/sweep_log_every_zero.toml"], 2, ["log_every"]),
    ("sweep negative duration", ["sweep", "{tmp}/sweep_duration_negative.toml"], 2,
     ["duration_s"]),
    ("sweep NaN duration", ["sweep", "{tmp}/sweep_duration_nan.toml"], 2,
     ["duration_s", "finite"]),
    ("sweep negative seed", ["sweep", "{tmp}/sweep_seed_negative.toml"], 2, ["seed"]),
    ("sweep param seed", ["sweep", "{tmp}/sweep_param_seed.toml"], 2,
     ["every sample gets its own seed"]),
    ("sweep param into a value", ["sweep", "{tmp}/sweep_param_section.toml"], 2,
     ["is a value, not a section"]),
    ("sweep no name", ["sweep", "{tmp}/sweep_no_name.toml"], 2, ["name", "Field required"]),
    ("sweep no metrics", ["sweep", "{tmp}/sweep_no_metrics.toml"], 2, ["metrics"]),
    ("sweep unknown metric", ["sweep", "{tmp}/sweep_unknown_metric.toml"], 2,
     ["unknown metrics ['magic']"]),
    ("sweep repeated metric", ["sweep", "{tmp}/sweep_repeated_metric.toml"], 2,
     ["metrics repeat"]),
    ("sweep unknown scenario", ["sweep", "{tmp}/sweep_unknown_scenario.toml"], 2,
     ["not sweepable"]),
    ("sweep no param", ["sweep", "{tmp}/sweep_no_param.toml"], 2, ["param"]),
    ("sweep unknown top key", ["sweep", "{tmp}/sweep_unknown_top_key.toml"], 2, ["colour"]),
    ("sweep base missing", ["sweep", "{tmp}/sweep_base_missing.toml"], 2, ["no.toml"]),
    ("sweep base invalid", ["sweep", "{tmp}/sweep_base_invalid.toml"], 2,
     ["idapbc.kd: unknown key"]),
    ("sweep all samples invalid", ["sweep", "{tmp}/sweep_all_invalid.toml", "--out",
                                   "{tmp}/sw"], 2, ["no sample has a valid configuration",
                                                     "idapbc.m_d"]),
    ("sweep huge log", ["sweep", "{tmp}/sweep_huge_log.toml", "--out", "{tmp}/sw"], 2,
     ["GiB"]),
    ("sweep grid too big", ["sweep", "{tmp}/sweep_grid_too_big.toml"], 2,
     ["more than 250000", "split it"]),
    ("sweep sample out of range", ["sweep", "{tmp}/sweep_ok.toml", "--sample", "9"], 2,
     ["--sample must be in [0, 1]"]),
    ("sweep workers negative", ["sweep", "{tmp}/sweep_ok.toml", "--workers", "-1"], 2,
     ["--workers"]),
    ("sweep workers and scheduler", ["sweep", "{tmp}/sweep_ok.toml", "--workers", "2",
                                     "--scheduler", "tcp://127.0.0.1:1"], 2, ["not both"]),
    ("sweep scheduler address", ["sweep", "{tmp}/sweep_ok.toml", "--out", "{tmp}/sw",
                                 "--scheduler", "localhost"], 2, ["tcp://HOST:8786"]),
    ("sweep out is a file", ["sweep", "{tmp}/sweep_ok.toml", "--out", "{tmp}/afile"], 2,
     ["is a file"]),
    ("sweep out is foreign", ["sweep", "{tmp}/sweep_ok.toml", "--out", "{tmp}/foreign"], 2,
     ["holds no sweep"]),
    # a case whose loop is unstable about hover (N = 0.06 under the paper's tracker: its
    # least stable mode grows at about +0.035 1/s), refused before it flies
    ("run unstable loop", ["run", "hover-push", "--out", "{tmp}/hp", "--set",
                           "experiments.hover_push.N_small=[[0.06,0,0],[0,0.06,0],[0,0,0.0274]]"],
     2, ["hover-push, case small", "unstable about hover", "+0.03", "--no-stability-check"]),
    ("run heavy vehicle beyond the rotors", ["run", "hover-push", "--stack", "realistic",
                                             "--out", "{tmp}/hp", "--set",
                                             "experiments.hover_push.heavy_vehicle_factor=3"],
     2, ["heavy_vehicle_factor", "omega_max_radps"]),
    # config show
    ("config show unknown preset", ["config", "show", "nope"], 2, ["unknown preset"]),
    ("config show bad set", ["config", "show", "--set", "idapbc.k_d=-1"], 2,
     ["idapbc.k_d", "greater than 0"]),
]


@pytest.mark.parametrize("case,args,code,words", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input(tmp_path, case, args, code, words):
    _files(tmp_path)
    _sweep_specs(tmp_path)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    before = _snapshot(tmp_path)
    res = runner.invoke(app, argv)
    text = " ".join(res.output.split())
    assert res.exit_code == code, (case, res.output)
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    for w in words:
        assert w in text, (case, w, res.output)
    # nothing was started: nothing anywhere under the folder changed (hidden files included)
    assert _snapshot(tmp_path) == before, case


def _snapshot(root: Path) -> dict[str, bytes | str]:
    out: dict[str, bytes | str] = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        out[rel] = "<dir>" if p.is_dir() else p.read_bytes()
    return out


def test_unreachable_scheduler_is_an_error_not_a_hang(tmp_path):
    _sweep_specs(tmp_path)
    res = runner.invoke(app, ["sweep", str(tmp_path / "sweep_ok.toml"), "--out",
                              str(tmp_path / "sw"), "--scheduler", "tcp://127.0.0.1:9"])
    assert res.exit_code == 2, res.output
    assert "cannot reach the Dask scheduler" in " ".join(res.output.split())
    assert not list((tmp_path / "sw" / "chunks").glob("*.parquet"))


def test_remark1_warning_is_shown_once_and_readable():
    res = runner.invoke(app, ["config", "show", "--set", "idapbc.k_d=50"])
    assert res.exit_code == 0
    assert res.output.count("Remark 1 does not hold") == 1
    assert "Remark1Warning" not in res.output and "warnings.warn" not in res.output
    assert "does NOT hold" in res.output


# ---------------------------------------------------------------------------------------
# output folders and interrupted work


def test_interrupted_run_says_so_and_keeps_the_folder(tmp_path, monkeypatch):
    from aphi.experiments import REGISTRY

    out = tmp_path / "hp"
    short = ["--set", "experiments.hover_push.duration_s=2", "--set",
             "experiments.hover_push.damping_scan=[1.0]"]
    assert runner.invoke(app, ["run", "hover-push", "--out", str(out), *short]).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    exp = REGISTRY["hover-push"]

    def interrupted(cfg, out_dir, progress):
        (out_dir / "log_small.parquet").write_bytes(b"half")
        raise KeyboardInterrupt

    def patched(e):
        return e.__class__(e.name, e.title, e.paper_section, interrupted, e.key_metrics,
                           e.settings, e.preflight)

    monkeypatch.setitem(REGISTRY, "hover-push", patched(exp))
    res = runner.invoke(app, ["run", "hover-push", "--out", str(out), *short])
    assert res.exit_code == 130
    assert "interrupted" in res.output and "as it was" in res.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not list(tmp_path.glob(".hp.*"))
    # the same for the report of reproduce: nothing of a half-done report appears
    for name, e in list(REGISTRY.items()):
        monkeypatch.setitem(REGISTRY, name, patched(e))
    res = runner.invoke(app, ["reproduce", "--jobs", "1", "--out", str(tmp_path / "report"),
                              *short])                   # --jobs 1: the patch acts in-process
    assert res.exit_code == 130 and not (tmp_path / "report").exists()
    assert not list(tmp_path.glob(".report.*"))


def test_interrupted_sweep_keeps_its_chunks_and_resumes(tmp_path, monkeypatch):
    import aphi.sweep.runner as sweep_runner

    _sweep_specs(tmp_path)
    spec = str(tmp_path / "sweep_ok.toml")
    ref = runner.invoke(app, ["sweep", spec, "--out", str(tmp_path / "ref")])
    assert ref.exit_code == 0, ref.output
    real = sweep_runner.run_chunk
    calls = []

    def once(*a, **k):
        calls.append(1)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(sweep_runner, "run_chunk", once)
    res = runner.invoke(app, ["sweep", spec, "--out", str(tmp_path / "sw")])
    assert res.exit_code == 130 and "--resume" in " ".join(res.output.split())
    assert len(list((tmp_path / "sw" / "chunks").glob("chunk_*.parquet"))) == 1
    assert not (tmp_path / "sw" / "summary.json").exists()
    monkeypatch.setattr(sweep_runner, "run_chunk", real)
    res = runner.invoke(app, ["sweep", spec, "--out", str(tmp_path / "sw")])
    assert res.exit_code == 2 and "--resume" in res.output          # refuses to overwrite
    res = runner.invoke(app, ["sweep", spec, "--out", str(tmp_path / "sw"), "--resume"])
    assert res.exit_code == 0, res.output
    import pyarrow.parquet as pq

    assert (pq.read_table(tmp_path / "sw" / "samples.parquet").to_pylist()
            == pq.read_table(tmp_path / "ref" / "samples.parquet").to_pylist())


def test_resume_refuses_a_changed_base_and_recomputes_a_truncated_chunk(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text('base = "paper"\n[idapbc]\nk_d = 1.0\n')
    spec = _spec(tmp_path, "s", SHORT_SWEEP.replace('scenario = "hover"',
                                                    'scenario = "hover"\nbase = "base.toml"'))
    out = tmp_path / "sw"
    assert runner.invoke(app, ["sweep", spec, "--out", str(out)]).exit_code == 0
    table = (out / "samples.parquet").read_bytes()
    # a truncated chunk (a write cut short) is named and recomputed
    chunk = out / "chunks" / "chunk_00001.parquet"
    chunk.write_bytes(chunk.read_bytes()[:50])
    res = runner.invoke(app, ["sweep", spec, "--out", str(out), "--resume"])
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    assert ("chunk_00001.parquet does not match the checksum" in text
            and "recomputing" in text)
    assert (out / "samples.parquet").read_bytes() == table
    # one flipped byte of the same size is found by the checksum too
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    res = runner.invoke(app, ["sweep", spec, "--out", str(out), "--resume"])
    assert res.exit_code == 0 and "does not match the checksum" in " ".join(res.output.split())
    assert (out / "samples.parquet").read_bytes() == table
    # the base file changed: resuming would mix two configurations
    base.write_text('base = "paper"\n[idapbc]\nk_d = 2.0\n')
    chunk.unlink()
    res = runner.invoke(app, ["sweep", spec, "--out", str(out), "--resume"])
    assert res.exit_code == 2
    assert "another configuration" in " ".join(res.output.split())
    # a different spec cannot resume this folder either
    other = _spec(tmp_path, "other", SHORT_SWEEP.replace("[0.0, 1.0]", "[0.0, 3.0]"))
    res = runner.invoke(app, ["sweep", other, "--out", str(out), "--resume"])
    assert res.exit_code == 2 and "different sweep spec" in " ".join(res.output.split())


def test_sweep_over_strings_and_vectors_plots(tmp_path):
    spec = _spec(tmp_path, "s", SHORT_SWEEP.replace(
        'key = "idapbc.k_bar_T"\nvalues = [0.0, 1.0]',
        'key = "sensing.wrench_source"\nvalues = ["true", "observer"]\n[[param]]\n'
        'key = "tracker.K_p_pos"\nvalues = [[2.0, 2.0, 9.0], [1.0, 1.0, 9.0]]'))
    out = tmp_path / "sw"
    res = runner.invoke(app, ["sweep", spec, "--out", str(out)])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] == 4
    assert {"rms_position_error_m_vs_sensing.wrench_source.png",
            "rms_position_error_m_heatmap.png"} <= set(summary["files"])
    res = runner.invoke(app, ["sweep", spec, "--out", str(out), "--resume"])
    assert res.exit_code == 0 and "0 chunks computed" in res.output   # lists compare equal


def test_immutable_output_folder_is_refused_before_the_work(tmp_path):
    _sweep_specs(tmp_path)
    with immutable_folder(tmp_path / "locked") as locked:
        for argv in (["run", "hover-push", "--out", str(locked / "hp")],
                     ["reproduce", "--out", str(locked / "r")],
                     ["sweep", str(tmp_path / "sweep_ok.toml"), "--out", str(locked / "s")]):
            res = runner.invoke(app, argv)
            assert res.exit_code == 2, (argv, res.output)
            assert "cannot" in res.output


# ---------------------------------------------------------------------------------------
# the Python API: signals


def _api_cases():
    cfg = load_config("paper")
    ctrl = IdaPbc(cfg.vehicle, cfg.idapbc)
    trk = PositionTracker(cfg.vehicle, cfg.tracker)
    sensor = FtSensor(cfg.sensing.ft_sensor, cfg.vehicle.tool)
    pipe = FtPipeline(cfg.sensing.ft_pipeline, cfg.vehicle.tool, 1000.0)
    obs = WrenchObserver(cfg.vehicle, 10.0, 1e-3)
    mom = MomentumObserver(cfg.vehicle, 10.0, 1e-3)
    imu = ImuModel()
    mc = MocapModel()
    q, qd, z3, z4, z6 = np.zeros(6), np.zeros(6), np.zeros(3), np.zeros(4), np.zeros(6)
    nan3 = np.array([0.0, np.nan, 0.0])
    sing = np.array([0.0, 0.0, 0.0, 0.0, np.pi / 2, 0.0])
    huge = np.full(6, 1e300)
    u = np.array([14.6, 0, 0, 0])
    obs.update(q, qd, u)
    mom.update(q, qd, u)
    V, G = cfg.vehicle, cfg.idapbc
    return [
        ("IdaPbc short q", lambda: ctrl.input(q[:5], qd, z6, z3, z4), ValueError, "q must"),
        ("IdaPbc NaN wrench", lambda: ctrl.input(q, qd, np.r_[np.nan, z6[1:]], z3, z4),
         ValueError, "w_ext"),
        ("IdaPbc singular", lambda: ctrl.input(sing, qd, z6, z3, z4), SingularAttitudeError,
         "singularity"),
        ("IdaPbc text", lambda: ctrl.input("up", qd, z6, z3, z4), ValueError, "q must be"),
        ("IdaPbc huge", lambda: ctrl.input(q, huge, z6, z3, z4), FloatingPointError,
         "non-finite"),
        ("tracker NaN position", lambda: trk.command(np.r_[np.nan, q[1:]], qd, z3),
         ValueError, "q contains"),
        ("tracker NaN press", lambda: trk.command(q, qd, z3, f_press=float("nan")),
         ValueError, "f_press"),
        ("tracker short set point", lambda: trk.command(q, qd, z3[:2]), ValueError, "p_d"),
        ("sensor short wrench", lambda: sensor.measure(z3, z6[:3]), ValueError, "w_tip_world"),
        ("sensor NaN wrench", lambda: sensor.measure(z3, np.r_[np.nan, z6[1:]]), ValueError,
         "w_tip_world"),
        ("sensor NaN attitude", lambda: sensor.measure(nan3, z6), ValueError, "eta"),
        ("sensor short attitude", lambda: sensor.measure(z3[:2], z6), ValueError, "eta"),
        ("sensor singular attitude", lambda: sensor.measure(np.array([0, np.pi / 2, 0]), z6),
         SingularAttitudeError, "eta"),
        ("sensor short rate", lambda: sensor.measure(z3, z6, omega_body=z3[:1]), ValueError,
         "omega_body"),
        ("sensor bad g", lambda: FtSensor(cfg.sensing.ft_sensor, cfg.vehicle.tool, g=-9.81),
         ValueError, "g must be > 0"),
        ("pipeline short reading", lambda: pipe.update(z3, z3), ValueError, "w_meas"),
        ("pipeline NaN attitude", lambda: pipe.update(z6, nan3), ValueError, "eta"),
        ("pipeline short attitude", lambda: pipe.update(z6, z3[:2]), ValueError, "eta"),
        ("pipeline flag text", lambda: pipe.update(z6, z3, saturated="yes"), ValueError,
         "saturated"),
        ("pipeline bad rate", lambda: FtPipeline(cfg.sensing.ft_pipeline, cfg.vehicle.tool,
                                                 0.0), ValueError, "rate_hz"),
        ("observer short q", lambda: obs.update(q[:3], qd, u), ValueError, "q must"),
        ("observer NaN rate", lambda: obs.update(q, np.r_[np.nan, qd[1:]], u), ValueError,
         "q_dot"),
        ("observer singular", lambda: obs.update(sing, qd, u), SingularAttitudeError,
         "singularity"),
        ("observer huge", lambda: obs.update(q, huge, u), FloatingPointError, "non-finite"),
        ("observer bad gain", lambda: WrenchObserver(cfg.vehicle, -1.0), ValueError, "c_o"),
        ("observer bad dt", lambda: WrenchObserver(cfg.vehicle, 10.0, 0.0), ValueError, "dt"),
        ("momentum huge", lambda: mom.update(q, huge, u), FloatingPointError, "non-finite"),
        ("momentum bad gain", lambda: MomentumObserver(cfg.vehicle, [1.0, 2.0]), ValueError,
         "gain"),
        ("imu NaN rate", lambda: imu.measure(z3, z3, nan3), ValueError, "omega_body"),
        ("imu short acceleration", lambda: imu.measure(z3, z3[:2], z3), ValueError,
         "p_dd_world"),
        ("imu bias length", lambda: ImuModel(acc_bias=[0.1]), ValueError, "acc_bias"),
        ("mocap NaN time", lambda: mc.sample(float("nan"), z3, z3), ValueError, "t must"),
        ("mocap NaN position", lambda: mc.sample(0.0, nan3, z3), ValueError, "position"),
        ("mocap reversed window", lambda: MocapModel(dropout_windows=[(1.0, 0.5)]), ValueError,
         "t1 > t0"),
        ("mocap negative latency", lambda: MocapModel(latency_s=-0.1), ValueError,
         "latency_s"),
        ("scenario NaN reference", lambda: Scenario(np.array([[0, np.nan, 0, -1]]), 1.0),
         ValueError, "non-finite"),
        ("scenario duration", lambda: Scenario(np.array([[0, 0, 0, -1]]), -1.0), ValueError,
         "duration_s"),
        ("scenario unsorted", lambda: Scenario(np.array([[1, 0, 0, -1], [0, 0, 0, -1]]), 1.0),
         ValueError, "strictly increasing"),
        ("scenario x0", lambda: Scenario(np.array([[0, 0, 0, -1]]), 1.0, x0=np.zeros(11)),
         ValueError, "x0"),
        ("simulate huge log", lambda: simulate(cfg, Scenario.hover(cfg, 1e10)), ValueError,
         "GiB"),
        ("load_config unknown", lambda: load_config("paper", ["idapbc.kd=1"]), ConfigError,
         "unknown key"),
        ("disturbance short", lambda: damping_injection_disturbance(q, qd, q[:5], qd, V, G),
         ValueError, "q_meas"),
        ("disturbance singular", lambda: wrench_compensation_disturbance(
            sing[3:], z3, z6, z6, V, G), SingularAttitudeError, "eta"),
        ("closed-loop torque NaN", lambda: closed_loop_torque_noise(z3, nan3, V, G),
         ValueError, "tau_noise"),
        # exact shapes (never flattened) and real numbers (never a dropped imaginary part)
        ("IdaPbc (6,1) q", lambda: ctrl.input(q.reshape(6, 1), qd, z6, z3, u), ValueError,
         "q must have shape (6,), got shape (6, 1)"),
        ("IdaPbc (3,2) wrench", lambda: ctrl.input(q, qd, z6.reshape(3, 2), z3, u),
         ValueError, "w_ext must have shape (6,), got shape (3, 2)"),
        ("IdaPbc complex rate", lambda: ctrl.input(q, qd + 0j, z6, z3, u), ValueError,
         "q_dot must be 6 real numbers, got complex numbers"),
        ("IdaPbc boolean set point", lambda: ctrl.input(q, qd, z6, np.array([True] * 3), u),
         ValueError, "eta_star must be 3 real numbers, got booleans"),
        ("IdaPbc (2,2) feed-forward", lambda: ctrl.input(q, qd, z6, z3, z4.reshape(2, 2)),
         ValueError, "shape (4,)"),
        ("tracker (3,1) set point", lambda: trk.command(q, qd, z3.reshape(3, 1)), ValueError,
         "p_d must have shape (3,)"),
        ("tracker complex press", lambda: trk.command(q, qd, z3, f_press=1 + 1j), ValueError,
         "f_press must be a real number, got complex numbers"),
        ("tracker boolean press", lambda: trk.command(q, qd, z3, f_press=True), ValueError,
         "f_press must be a real number, got booleans"),
        ("tracker (1,) press", lambda: trk.command(q, qd, z3, f_press=np.ones(1)), ValueError,
         "f_press must be one number"),
        ("sensor (6,1) wrench", lambda: sensor.measure(z3, z6.reshape(6, 1)), ValueError,
         "w_tip_world must have shape (6,)"),
        ("sensor complex attitude", lambda: sensor.measure(z3 + 1j, z6), ValueError,
         "eta must be 3 real numbers"),
        ("pipeline (3,2) reading", lambda: pipe.update(z6.reshape(3, 2), z3), ValueError,
         "w_meas must have shape (6,)"),
        ("observer (6,1) q", lambda: obs.update(q.reshape(6, 1), qd, u), ValueError,
         "q must have shape (6,)"),
        ("observer complex input", lambda: obs.update(q, qd, u + 1j), ValueError,
         "complex numbers"),
        ("momentum complex rate", lambda: mom.update(q, qd + 1j, u), ValueError,
         "q_dot must be 6 real numbers"),
        ("observer complex gain", lambda: WrenchObserver(cfg.vehicle, 10 + 1j, 1e-3),
         ValueError, "c_o must be a positive number or 6 positive numbers, got complex"),
        ("observer boolean dt", lambda: WrenchObserver(cfg.vehicle, 10.0, True), ValueError,
         "dt must be a real number, got booleans"),
        ("imu (3,1) acceleration", lambda: imu.measure(z3, z3.reshape(3, 1), z3), ValueError,
         "p_dd_world must have shape (3,)"),
        ("mocap complex time", lambda: mc.sample(1j, z3, z3), ValueError,
         "t must be a real number, got complex numbers"),
        ("mocap text time", lambda: mc.sample("now", z3, z3), ValueError, "t must be"),
        ("scenario complex reference", lambda: Scenario(np.array([[0, 0, 0, -1 + 1j]]), 1.0),
         ValueError, "Scenario.reference must be a table of real numbers, got complex"),
        ("scenario text duration", lambda: Scenario(np.array([[0, 0, 0, -1.0]]), "1"),
         ValueError, "Scenario.duration_s must be a real number"),
        ("scenario fractional log_every", lambda: Scenario(np.array([[0, 0, 0, -1.0]]), 1.0,
                                                            log_every=2.5), ValueError,
         "log_every must be an integer"),
        ("scenario (12,1) x0", lambda: Scenario(np.array([[0, 0, 0, -1.0]]), 1.0,
                                                x0=np.zeros((12, 1))), ValueError,
         "x0 must be 12 finite numbers"),
        ("seed above 64 bits", lambda: load_config("paper", [f"seed={2**64}"]), ConfigError,
         "seed"),
        ("preset shadowed by nothing", lambda: load_config("no-such-preset"), ConfigError,
         "unknown preset"),
    ]


API = _api_cases()


@pytest.mark.parametrize("i", range(len(API)), ids=[c[0] for c in API])
def test_api_bad_input(i):
    name, call, exc, words = API[i]
    with pytest.raises(exc) as info:
        call()
    assert words in str(info.value), (name, str(info.value))


def test_a_nan_sensor_sample_is_held_not_passed_on():
    """A non-finite F/T reading is a bad sample by design: the pipeline holds the last good
    one and counts it (nothing non-finite reaches the controller)."""
    cfg = load_config("paper")
    pipe = FtPipeline(cfg.sensing.ft_pipeline, cfg.vehicle.tool, 1000.0)
    good = pipe.update(np.array([0.1, 0, 0, 0, 0, 0]), np.zeros(3))
    bad = pipe.update(np.full(6, np.nan), np.zeros(3))
    assert bad.bad_samples == 1 and np.all(np.isfinite(bad.com))
    np.testing.assert_array_equal(bad.raw, good.raw)
