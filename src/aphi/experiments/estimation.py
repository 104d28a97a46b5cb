"""Experiment ``estimation``: F/T sensor versus wrench observer (paper Sec. 3.3, Fig. 5).

Scenario: the quadrotor hovers under IDA-PBC with the F/T pipeline in the loop (the
controller's wrench comes from the sensor), while a sequence of trapezoidal forces and torques
along every axis is applied at the tool tip. The state used by the controller and the
observers carries the noise (34) of ``experiments.estimation.*_noise_*``; the observers'
model has a small mass error (``mass_error``). These run as the model's ``sensing.noise.*``
and ``sensing.observer.mass_error`` unless the user sets those explicitly (:data:`SETTINGS`).
Both observers and every pipeline stage run side by side on the same flight.

Two variants fly the same pushes: ``white`` (white state noise only) and ``biased`` (the same
noise plus a constant attitude-estimate error ``attitude_bias_rad`` of about 0.3 deg, the
low-frequency error a real motion-capture/IMU estimate has). Compared against the true
external wrench at the CoM (``[f world, tau body]``), per variant, axis and source
(``ft_raw``, ``ft_filtered``, ``ft_unbiased`` taken to the CoM with (70)+(72), ``observer``,
``momentum_observer``):

* ``rmse``: root-mean-square error after the start-up tare window,
* ``offset``: mean error in the quiet hover before the first push (model errors),
* ``tracking_rmse``: RMSE of the error less that offset (what the paper calls oscillations),
* ``lag_s``: the delay that maximizes the cross-correlation with the truth (0-0.5 s),
* ``noise_std``: standard deviation of the error in the quiet hover.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.explicit import set_path
from aphi.config.models import AphiConfig, WrenchProfileConfig
from aphi.experiments.registry import Claim, ExperimentResult, Progress, register
from aphi.experiments.settings import ExperimentSettings, ModelSetting, Requirement
from aphi.model.frames import rotation_zyx
from aphi.sensing.ft_frames import sensor_to_body_aligned, sensor_to_com
from aphi.sim.log import SimLog
from aphi.sim.simulator import Scenario, check_run_size, simulate

__all__ = ["AXES", "SETTINGS", "SOURCES", "VARIANTS", "estimation_metrics", "experiment_config",
           "push_sequence", "run_estimation", "source_signals"]

AXES = ("f_x", "f_y", "f_z", "tau_x", "tau_y", "tau_z")
SOURCES = ("ft_raw", "ft_filtered", "ft_unbiased", "observer", "momentum_observer")


def _trapezoid(start: float, axis: int, amplitude: float, ramp: float, hold: float
               ) -> WrenchProfileConfig:
    tab = np.zeros((4, 7))
    tab[:, 0] = [0.0, ramp, ramp + hold, 2 * ramp + hold]
    tab[1:3, 1 + axis] = amplitude
    return WrenchProfileConfig(profile="table", start_s=start, table=tab.tolist(),
                               point="tool_tip")


def push_sequence(cfg: AphiConfig) -> list[WrenchProfileConfig]:
    """One trapezoid per axis at the tool tip: forces (N) then torques (N m), world frame."""
    e = cfg.experiments.estimation
    out = []
    for j, amp in enumerate(e.amplitudes):
        if amp != 0.0:
            out.append(_trapezoid(e.first_push_s + j * e.period_s, j, amp, e.ramp_s, e.hold_s))
    return out


VARIANTS = ("white", "biased")

SETTINGS = ExperimentSettings(
    "estimation", "estimation",
    model=(ModelSetting("sensing.wrench_source", "wrench_source"),
           ModelSetting("sensing.observer.mass_error", "mass_error"),
           ModelSetting("sensing.noise.position_m", "position_noise_m"),
           ModelSetting("sensing.noise.attitude_rad", "attitude_noise_rad"),
           ModelSetting("sensing.noise.velocity_mps", "velocity_noise_mps"),
           ModelSetting("sensing.noise.euler_rate_radps", "euler_rate_noise_radps")),
    per_case=(("sensing.noise.attitude_bias_rad",
               "experiments.estimation.attitude_bias_rad (the biased variant; the white "
               "variant has none)"),),
    requires=(Requirement("physics", "builtin", "runs on the built-in physics only"),),
)


def experiment_config(cfg: AphiConfig, variant: str = "biased") -> AphiConfig:
    """The model of the experiment's ``variant`` (:data:`SETTINGS`; a user's explicit model
    setting wins over the experiment's own value)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    c = SETTINGS.resolve(cfg)
    bias = c.experiments.estimation.attitude_bias_rad
    set_path(c, "sensing.noise.attitude_bias_rad",
             np.array(bias) if variant == "biased" else np.zeros(3))
    if c.sensing.wrench_source == "ft_sensor":
        c.check_ft_rates()
    return c


def preflight(cfg: AphiConfig) -> None:
    """Build both variants' flights and the closed-loop flights; check the quiet hover
    before the first push and the log sizes."""
    cfgs = [experiment_config(cfg, v) for v in VARIANTS]
    cfgs[0].check_ft_rates()                 # the F/T pipeline runs in every flight
    e = cfg.experiments.estimation
    tare = cfg.sensing.ft_pipeline.bias_initial_window_s
    if e.first_push_s - 0.05 - tare < 0.1:
        raise ValueError(
            f"experiments.estimation.first_push_s ({e.first_push_s:g} s) leaves less than "
            f"0.1 s of quiet hover after the F/T tare window "
            f"(sensing.ft_pipeline.bias_initial_window_s = {tare:g} s) to measure offsets "
            "and noise")
    check_run_size(cfgs, [_scenario(c) for c in cfgs])


def _scenario(c: AphiConfig) -> Scenario:
    e = c.experiments.estimation
    sc = Scenario.hover(c, e.duration_s, c.experiments.hover_push.hover_position_world_m,
                        push_sequence(c))
    sc.sensing = "all"
    return sc


def source_signals(log: SimLog, cfg: AphiConfig) -> dict[str, np.ndarray]:
    """Each source's estimate of the CoM wrench ``[f world, tau body]`` (n, 6)."""
    tool = cfg.vehicle.tool
    R_SB = np.asarray(tool.R_sensor_to_body, dtype=float)
    d_s = np.asarray(tool.d_s_body_m, dtype=float)
    eta = log["q_meas"][:, 3:6]
    R = np.empty((3, 3))
    ws = np.empty(6)
    out: dict[str, np.ndarray] = {}
    for name in ("ft_raw", "ft_filtered", "ft_unbiased"):
        sig = log[name]
        com = np.empty_like(sig)
        for k in range(sig.shape[0]):
            rotation_zyx(eta[k], R)
            sensor_to_body_aligned(R_SB, sig[k], ws)
            sensor_to_com(R, d_s, ws, com[k])
        out[name] = com
    out["observer"] = log["w_observer"]
    out["momentum_observer"] = log["w_momentum"]
    return out


def _lag(t: np.ndarray, est: np.ndarray, truth: np.ndarray, max_lag_s: float = 0.5) -> float:
    dt = float(t[1] - t[0])
    a = truth - truth.mean()
    b = est - est.mean()
    if float(np.abs(a).max()) == 0.0:
        return float("nan")
    n = int(max_lag_s / dt)
    best, arg = -np.inf, 0
    for lag in range(n + 1):
        c = float(np.dot(a[: len(a) - lag], b[lag:]))
        if c > best:
            best, arg = c, lag
    return round(arg * dt, 9)


def estimation_metrics(cfg: AphiConfig, log: SimLog) -> dict[str, Any]:
    e = cfg.experiments.estimation
    t = log.t
    truth = log["w_ext"]
    sig = source_signals(log, cfg)
    after = t >= cfg.sensing.ft_pipeline.bias_initial_window_s
    quiet = (t >= cfg.sensing.ft_pipeline.bias_initial_window_s) & (t < e.first_push_s - 0.05)
    out: dict[str, Any] = {}
    for name, est in sig.items():
        err = est - truth
        per_axis = {}
        for j, axis in enumerate(AXES):
            excited = np.abs(truth[:, j]).max() > 0.0
            offset = float(np.mean(err[quiet, j]))
            per_axis[axis] = {
                "rmse": float(np.sqrt(np.mean(err[after, j] ** 2))),
                "offset": offset,
                "tracking_rmse": float(np.sqrt(np.mean((err[after, j] - offset) ** 2))),
                "lag_s": _lag(t[after], est[after, j], truth[after, j]) if excited else None,
                "noise_std": float(np.std(err[quiet, j])),
            }
        out[name] = per_axis
    return out


def _figure(cfg: AphiConfig, log: SimLog, out_dir: Path, filename: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sig = source_signals(log, cfg)
    t = log.t
    truth = log["w_ext"]
    # drawing order: noisiest first, the truth last (on top)
    style = {"momentum_observer": ("tab:orange", 0.7, "momentum observer"),
             "observer": ("tab:red", 0.8, "Lyapunov observer"),
             "ft_raw": ("tab:blue", 0.6, "raw sensor"),
             "ft_filtered": ("tab:green", 1.2, "low-pass filtered"),
             "ft_unbiased": ("k", 1.4, "filtered, bias removed")}
    e = cfg.experiments.estimation
    fig, axes = plt.subplots(6, 1, figsize=(11, 14), sharex=True)
    units = ["N"] * 3 + ["N m"] * 3
    for j, ax in enumerate(axes):
        for name, (color, lw, label) in style.items():
            ax.plot(t, sig[name][:, j], color=color, lw=lw, label=label,
                    alpha=0.55 if name in ("ft_raw", "observer", "momentum_observer") else 1.0)
        ax.plot(t, truth[:, j], color="tab:cyan", lw=1.2, ls="--", label="true")
        ax.set_ylabel(f"{AXES[j]} ({units[j]})")
        ax.grid(alpha=0.3)
        # zoomed inset on the onset of this axis's own push
        t0 = e.first_push_s + j * e.period_s
        if j < len(e.amplitudes) and e.amplitudes[j] != 0.0:
            ins = ax.inset_axes((0.66, 0.42, 0.32, 0.55))
            win = (t > t0 - 0.1) & (t < t0 + e.ramp_s + 0.4)
            for name, (color, lw, _) in style.items():
                ins.plot(t[win], sig[name][win, j], color=color, lw=lw)
            ins.plot(t[win], truth[win, j], color="tab:cyan", lw=1.2, ls="--")
            ins.set_facecolor("0.96")
            ins.tick_params(labelsize=7)
            ax.indicate_inset_zoom(ins, edgecolor="0.4")
    axes[0].legend(loc="upper left", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("External wrench at the CoM: F/T sensor stages and observers against "
                      "the truth (force world, torque body)")
    fig.tight_layout()
    fig.savefig(out_dir / filename, dpi=110)
    plt.close(fig)
    return filename


def closed_loop_by_source(cfg: AphiConfig) -> dict[str, Any]:
    """The hover-push flight with each wrench source feeding the controller, under the
    state noise and model error of the ``biased`` variant, with the model's ``N`` (the
    preset's is hover-push's small case): what the source does to the interaction
    (identified inertia, settling, position error, wrench error). The source is this
    study's variable, so it replaces ``sensing.wrench_source`` in each flight."""
    from aphi.experiments.hover_push import case_metrics
    from aphi.experiments.hover_push import scenario as hover_push_scenario

    out: dict[str, Any] = {}
    for source in ("true", "ft_sensor", "observer", "momentum_observer"):
        c = experiment_config(cfg, "biased")
        set_path(c, "sensing.wrench_source", source)
        log = simulate(c, hover_push_scenario(c))
        m = case_metrics(c, log)
        err = log["w_ctrl"] - log["w_ext"]
        out[source] = {
            "identified_N": m["identified_N"],
            "identified_N_relative_error": m["identified_N_relative_error"],
            "settling_time_s": m["settling_time_s"],
            "peak_pitch_rad": m["peak_pitch_rad"],
            "max_position_error_m": m["max_position_error_m"],
            "wrench_error_rms_force_N": float(np.sqrt(np.mean(np.sum(err[:, :3] ** 2, 1)))),
            "wrench_error_rms_torque_Nm": float(np.sqrt(np.mean(np.sum(err[:, 3:] ** 2, 1)))),
        }
    return out


@register("estimation", "Wrench sensing: F/T sensor versus observers", "Sec. 3.3, Fig. 5",
          settings=SETTINGS, preflight=preflight)
def run_estimation(cfg: AphiConfig, out_dir: Path, progress: Progress) -> ExperimentResult:
    metrics: dict[str, Any] = {}
    logs: dict[str, SimLog] = {}
    cfgs: dict[str, AphiConfig] = {}
    for j, variant in enumerate(VARIANTS):
        c = cfgs[variant] = experiment_config(cfg, variant)
        sc = _scenario(c)

        def flight_progress(f: float, j: int = j, variant: str = variant) -> None:
            progress(f"flight ({variant})", 0.9 * (j + f) / len(VARIANTS))

        logs[variant] = simulate(c, sc, progress=flight_progress)
        logs[variant].to_parquet(out_dir / f"log_{variant}.parquet")
        metrics[variant] = estimation_metrics(c, logs[variant])
    progress("closed loop per source", 0.9)
    metrics["closed_loop"] = closed_loop_by_source(cfg)
    progress("figure", 0.95)
    figures = [_figure(cfgs[v], logs[v], out_dir, f"wrench_estimation_{v}.png")
               for v in VARIANTS]
    progress("done", 1.0)

    def m(variant: str, src: str, axis: str, key: str = "rmse") -> float:
        return float(metrics[variant][src][axis][key])

    c = cfgs["biased"]
    amp = np.asarray(c.experiments.estimation.amplitudes)
    predicted = -c.sensing.observer.mass_error * c.vehicle.m * c.vehicle.g
    claims = []
    for v in VARIANTS:
        sensor_xy = max(m(v, "ft_unbiased", "f_x"), m(v, "ft_unbiased", "f_y"))
        obs_xy = min(m(v, "observer", "f_x"), m(v, "observer", "f_y"))
        xy_pushed = bool(amp[0] != 0.0 or amp[1] != 0.0)
        claims.append(Claim(
            f"[{v}] The unbiased F/T sensor is more accurate than the observer on f_x, f_y",
            "Sec. 3.3, Fig. 5: 'for f_ex and f_ey, the observer performs worse than the sensor "
            "data'",
            ("" if xy_pushed else "not tested: no f_x or f_y push (experiments.estimation."
             "amplitudes); ")
            + f"RMSE f_x / f_y: sensor {m(v, 'ft_unbiased', 'f_x'):.3f} / "
            f"{m(v, 'ft_unbiased', 'f_y'):.3f} N, observer {m(v, 'observer', 'f_x'):.3f} / "
            f"{m(v, 'observer', 'f_y'):.3f} N", sensor_xy < obs_xy if xy_pushed else None))
        z = m(v, "observer", "f_z", "tracking_rmse")
        xy = min(m(v, "observer", "f_x", "tracking_rmse"),
                 m(v, "observer", "f_y", "tracking_rmse"))
        z_pushed = bool(amp[2] != 0.0 and xy_pushed)
        claims.append(Claim(
            f"[{v}] Apart from its offset, the observer tracks f_z (fully actuated) better "
            "than f_x, f_y",
            "Sec. 3.3: 'for f_ez, the observer tracks the sensor data much better ... although "
            "the model errors ... still causes some offsets, the overall estimation is less "
            "oscillatory'",
            ("" if z_pushed else "not tested: f_z and f_x or f_y must both be pushed "
             "(experiments.estimation.amplitudes); ")
            + f"observer tracking RMSE f_z {z:.3f} N vs f_x "
            f"{m(v, 'observer', 'f_x', 'tracking_rmse'):.3f}, f_y "
            f"{m(v, 'observer', 'f_y', 'tracking_rmse'):.3f} N", z < xy if z_pushed else None))
    offset = m("biased", "observer", "f_z", "offset")
    mass_err = c.sensing.observer.mass_error != 0.0
    claims.append(Claim(
        "A model (mass) error gives the observer a steady offset",
        "Sec. 3.3: 'imprecise mass of the system still causes some offsets'",
        ("" if mass_err else "not tested: the observers' model has no mass error "
         "(sensing.observer.mass_error = 0); ")
        + f"observer f_z offset in hover {offset:.3f} N; predicted -(m_hat - m) g = "
        f"{predicted:.3f} N", abs(offset - predicted) < 0.2 * abs(predicted) if mass_err
        else None))
    if c.sensing.state_source == "estimated":
        notes_state = ["sensing.state_source = 'estimated': the controller and observers see "
                       "the UKF estimate, so the state noise of experiments.estimation (and "
                       "the attitude bias of the biased variant) is not used"]
    else:
        notes_state = []
    notes = [
        "The Lyapunov observer is isotropic in translation (B = m I): with an exact model and "
        "white state noise its f_x, f_y and f_z errors are the same first-order lag and noise. "
        "The model errors simulated here act per axis: the mass error gives f_z an offset "
        "-(m_hat - m)(g - a_z) that also varies with the vertical acceleration, and an "
        "attitude-estimate bias gives f_x, f_y an offset of about u_t * bias. Neither makes "
        "f_z the better-tracked axis, so the paper's second finding is not reproduced; the "
        "oscillations it shows on f_x, f_y come from effects this simulation does not have "
        "(e.g. attitude-estimate dynamics coupling into u_t R e3, or unmodelled rotor "
        "dynamics). The sensor-beats-observer finding holds in every variant.",
        "The rotational channel of the Lyapunov observer is m/M_qr ~ 90 times faster than the "
        "translational one at the same scalar c_o, so with noisy Euler rates its torque "
        "estimate is nearly unfiltered (tau noise ~ c_o x rate noise); per-axis gains "
        "(sensing.observer.c_o = 6 numbers) fix that.",
        *notes_state,
    ]
    summary = ("biased: f_x,f_y RMSE sensor "
               f"{max(m('biased', 'ft_unbiased', 'f_x'), m('biased', 'ft_unbiased', 'f_y')):.3f}"
               f" N vs observer "
               f"{min(m('biased', 'observer', 'f_x'), m('biased', 'observer', 'f_y')):.3f} N")
    return ExperimentResult("estimation", metrics=metrics, claims=claims, figures=figures,
                            logs=[f"log_{v}.parquet" for v in VARIANTS], summary=summary,
                            notes=notes)
