"""Causal, step-by-step F/T processing (paper Sec. 3.2-3.3, Fig. 5).

Per sample (at the sensor rate):

1. **hold**: a sample that is not finite or that saturated is replaced by the last good one
   (and counted); nothing non-finite goes further;
2. **low-pass**: Butterworth of configurable order and cut-off, as second-order sections in
   transposed direct form II, unit DC gain, started at steady state on the first sample;
3. **bias removal** (sensor frame): during the first ``bias_initial_window_s`` the bias is the
   running mean of the filtered signal (tare); afterwards an exponential average with time
   constant ``bias_time_constant_s`` learns it while the robot is in free flight and freezes
   it in contact (contact from the signal with thresholds and a hold time, or from a flag);
4. **frames**: ``F_S -> F_Sb`` (70), to the CoM (72, corrected) for the controller and to the
   tool tip (71) in the world frame for display.

Each stage's output is kept (raw after hold, filtered, filtered and unbiased, CoM, tip).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._validation import as_attitude, as_vector
from aphi.config.models import FtPipelineConfig, ToolConfig
from aphi.model.frames import rotation_zyx
from aphi.sensing.ft_frames import sensor_to_body_aligned, sensor_to_com, sensor_to_tip

__all__ = [
    "FTP_WIDTH",
    "MAX_SECTIONS",
    "FtPipeline",
    "FtPipelineOutput",
    "FtPipelineParams",
    "butterworth_sos",
    "ft_pipeline_record",
    "ft_pipeline_step",
    "pipeline_delay_s",
]

(FTP_HOLD, FTP_BIAS, FTP_SUM, FTP_RAW, FTP_FILT, FTP_UNB, FTP_COM, FTP_TIP) = (
    0, 6, 12, 18, 24, 30, 36, 42)
FTP_T, FTP_N, FTP_LAST_CONTACT, FTP_CONTACT, FTP_BAD, FTP_INIT = 48, 49, 50, 51, 52, 53
FTP_WS = 54
FTP_WIDTH = 60
"""Layout of the per-vehicle pipeline state vector."""


def butterworth_sos(order: int, cutoff_hz: float, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Second-order sections ``(S, 6)`` and their unit-step initial state ``(S, 2)``.

    Parameters
    ----------
    order : int
        Butterworth order; 0 gives one pass-through section.
    cutoff_hz : float
        Cut-off (Hz), inside ``(0, rate_hz / 2)``.
    rate_hz : float
        Sample rate (Hz).
    """
    if order != 0 and not 0.0 < cutoff_hz < 0.5 * rate_hz:
        raise ValueError(f"lowpass_cutoff_hz ({cutoff_hz}) must be in (0, {0.5 * rate_hz}) Hz "
                         f"at a sensor rate of {rate_hz} Hz")
    sos, zi = _butterworth_design(int(order), float(cutoff_hz), float(rate_hz))
    return sos.copy(), zi.copy()


def pipeline_delay_s(cfg: FtPipelineConfig, rate_hz: float) -> float:
    """The pipeline's delay (s) at low frequency: its low-pass's group delay at DC plus half
    a sample of the hold. For a section ``B(z)/A(z)`` in ``z^-1`` the DC group delay is
    ``sum k b_k / sum b_k - sum k a_k / sum a_k`` samples (the derivative of the phase at
    ``omega = 0``), summed over the sections."""
    sos, _ = butterworth_sos(cfg.lowpass_order, cfg.lowpass_cutoff_hz, rate_hz)
    k = np.arange(3.0)
    samples = sum(float(k @ s[:3] / s[:3].sum() - k @ s[3:] / s[3:].sum()) for s in sos)
    return (samples + 0.5) / float(rate_hz)


@functools.lru_cache(maxsize=256)
def _butterworth_design(order: int, cutoff_hz: float, rate_hz: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    # the design of a batch's vehicles is usually the same: made once (callers get copies)
    if order == 0:
        return np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]]), np.zeros((1, 2))
    from scipy.signal import butter, sosfilt_zi

    sos = butter(order, cutoff_hz, btype="low", fs=rate_hz, output="sos")
    return np.ascontiguousarray(sos), np.ascontiguousarray(sosfilt_zi(sos))


class FtPipelineParams(NamedTuple):
    """The F/T pipeline's low-pass and bias learning (one vehicle; a batch has a leading
    vehicle axis)."""

    sos: np.ndarray  # (MAX_SECTIONS, 6)
    zi: np.ndarray  # (MAX_SECTIONS, 2)
    bias_tau: float  # s
    t_initial: float  # s, tare window
    f_thr: float    # N, contact threshold
    tau_thr: float  # N m
    hold: float     # s
    use_flag: int   # int: contact from the simulator's flag
    dt: float       # s, sample period
    R_SB: np.ndarray  # (3, 3) the mount the pipeline assumes: sensor to body
    d_s: np.ndarray  # (3,) sensor origin from the CoM, body
    d_l: np.ndarray  # (3,) tool tip from the sensor origin, body-aligned

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> FtPipelineParams:
        """The record of ``cfg.sensing.ft_pipeline`` at the sensor's rate."""
        return ft_pipeline_record(cfg.sensing.ft_pipeline, cfg.sensing.ft_sensor.rate_hz,
                                  cfg.vehicle.tool)


def ft_pipeline_record(cfg: FtPipelineConfig, rate_hz: float, tool: ToolConfig
                       ) -> FtPipelineParams:
    """The record of a pipeline (``cfg``) sampled at ``rate_hz`` for the sensor mounted on
    ``tool``; the low-pass padded to ``MAX_SECTIONS`` sections with pass-throughs."""
    a, b = butterworth_sos(cfg.lowpass_order, cfg.lowpass_cutoff_hz, rate_hz)
    sos = np.zeros((MAX_SECTIONS, 6))
    sos[:, 0] = 1.0
    sos[:, 3] = 1.0                                        # pass-through sections
    zi = np.zeros((MAX_SECTIONS, 2))
    sos[: a.shape[0]] = a
    zi[: b.shape[0]] = b
    return _pipeline_record(cfg, sos, zi, rate_hz, tool)


def _pipeline_record(cfg: FtPipelineConfig, sos: np.ndarray, zi: np.ndarray, rate_hz: float,
                     tool: ToolConfig) -> FtPipelineParams:
    """The record of ``cfg`` with the low-pass ``sos``/``zi`` (padded or not)."""
    return FtPipelineParams(sos, zi, float(cfg.bias_time_constant_s),
                            float(cfg.bias_initial_window_s), float(cfg.contact_force_N),
                            float(cfg.contact_torque_Nm), float(cfg.contact_hold_s),
                            int(cfg.contact_detection == "flag"), 1.0 / rate_hz,
                            np.ascontiguousarray(tool.R_sensor_to_body, dtype=float),
                            np.asarray(tool.d_s_body_m, dtype=float), tool.d_l_body_m)


@njit(cache=True, _nrt=False)
def ft_pipeline_step(f: FtPipelineParams, raw: np.ndarray, saturated: bool, contact_flag: bool,
                     R: np.ndarray, z: np.ndarray, st: np.ndarray) -> None:
    """Process one sample ``raw`` (6, sensor frame) with the pipeline ``f``
    (:func:`ft_pipeline_record`); results in ``st`` (layout ``FTP_*``), filter state in
    ``z (S, 2, 6)``. ``saturated``: the sensor flagged the sample; ``contact_flag``: the
    simulator's contact flag (used with ``f.use_flag``).

    ``R`` is the attitude the controller believes (for the CoM and tip transforms)."""
    R_SB, d_s, d_l, sos, zi, dt = f.R_SB, f.d_s, f.d_l, f.sos, f.zi, f.dt
    bias_tau, t_initial, contact_hold = f.bias_tau, f.t_initial, f.hold
    contact_force, contact_torque, use_flag = f.f_thr, f.tau_thr, f.use_flag != 0
    good = not saturated
    for i in range(6):
        if not math.isfinite(raw[i]):
            good = False
    if good:
        for i in range(6):
            st[FTP_HOLD + i] = raw[i]
    else:
        st[FTP_BAD] += 1.0
    # low-pass (transposed direct form II second-order sections)
    if st[FTP_INIT] == 0.0:
        for s in range(sos.shape[0]):
            for c in range(6):
                z[s, 0, c] = zi[s, 0] * st[FTP_HOLD + c]
                z[s, 1, c] = zi[s, 1] * st[FTP_HOLD + c]
        st[FTP_INIT] = 1.0
    for c in range(6):
        x = st[FTP_HOLD + c]
        st[FTP_RAW + c] = x
        for s in range(sos.shape[0]):
            y = sos[s, 0] * x + z[s, 0, c]
            z[s, 0, c] = sos[s, 1] * x - sos[s, 4] * y + z[s, 1, c]
            z[s, 1, c] = sos[s, 2] * x - sos[s, 5] * y
            x = y
        st[FTP_FILT + c] = x
    # bias: tare during the initial window, then learn in free flight only
    t = st[FTP_T]
    if t < t_initial:
        st[FTP_N] += 1.0
        for c in range(6):
            st[FTP_SUM + c] += st[FTP_FILT + c]
            st[FTP_BIAS + c] = st[FTP_SUM + c] / st[FTP_N]
        st[FTP_CONTACT] = 0.0
    else:
        if use_flag:
            touching = contact_flag
        else:
            f2 = 0.0
            t2 = 0.0
            for c in range(3):
                f2 += (st[FTP_FILT + c] - st[FTP_BIAS + c]) ** 2
                t2 += (st[FTP_FILT + 3 + c] - st[FTP_BIAS + 3 + c]) ** 2
            touching = f2 > contact_force * contact_force or t2 > contact_torque * contact_torque
        if touching:
            st[FTP_LAST_CONTACT] = t
        # the hold also covers the filter's transient after the contact ends
        contact = t - st[FTP_LAST_CONTACT] <= contact_hold
        st[FTP_CONTACT] = 1.0 if contact else 0.0
        if not contact:
            a = dt / (bias_tau + dt)
            for c in range(6):
                st[FTP_BIAS + c] += a * (st[FTP_FILT + c] - st[FTP_BIAS + c])
    for c in range(6):
        st[FTP_UNB + c] = st[FTP_FILT + c] - st[FTP_BIAS + c]
    # frames (70), (72), (71)
    ws = st[FTP_WS: FTP_WS + 6]
    sensor_to_body_aligned(R_SB, st[FTP_UNB: FTP_UNB + 6], ws)
    sensor_to_com(R, d_s, ws, st[FTP_COM: FTP_COM + 6])
    sensor_to_tip(R, d_l, ws, st[FTP_TIP: FTP_TIP + 6])
    st[FTP_T] = t + dt


def new_pipeline_state() -> np.ndarray:
    st = np.zeros(FTP_WIDTH)
    st[FTP_LAST_CONTACT] = -np.inf
    return st


@dataclass(frozen=True)
class FtPipelineOutput:
    """One sample through the pipeline (:meth:`FtPipeline.step`).

    Parameters
    ----------
    raw : ndarray
        The sample after the hold of bad samples, sensor frame (6,).
    filtered, unbiased : ndarray
        Low-passed; then with the bias removed (6,), sensor frame.
    com, tip : ndarray
        The wrench at the CoM for the controller and at the tool's tip (6,).
    bias : ndarray
        The bias estimate (6,), sensor frame.
    contact : bool
        Whether the contact detector says the tip touches.
    bad_samples : int
        Non-finite or out-of-range samples held so far.
    """

    raw: np.ndarray
    """After the hold of bad samples, sensor frame ``F_S`` (N, N m)."""
    filtered: np.ndarray
    unbiased: np.ndarray
    com: np.ndarray
    """``w_ext`` for the controller: ``[f world, tau body]`` at the CoM."""
    tip: np.ndarray
    """Tip wrench ``[f, tau]`` in the world frame."""
    bias: np.ndarray
    contact: bool
    bad_samples: int


class FtPipeline:
    """Step-by-step F/T processing (the kernel of the compiled loop).

    >>> p = FtPipeline(cfg.sensing.ft_pipeline, cfg.vehicle.tool, rate_hz=1000.0)  # doctest: +SKIP
    >>> out = p.update(w_meas, eta)        # -> FtPipelineOutput                    # doctest: +SKIP

    Parameters
    ----------
    cfg : FtPipelineConfig
        The pipeline's settings (low-pass, bias estimation, contact detection).
    tool : ToolConfig
        The sensor's mounting and the tool's lever arm (sensor-to-body rotation, offsets).
    rate_hz : float
        Rate at which :meth:`update` is called (Hz, > 0): the filters' sample rate.
    """

    def __init__(self, cfg: FtPipelineConfig, tool: ToolConfig, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.cfg = cfg
        self.dt = 1.0 / rate_hz
        self.sos, self.zi = butterworth_sos(cfg.lowpass_order, cfg.lowpass_cutoff_hz, rate_hz)
        self.z = np.zeros((self.sos.shape[0], 2, 6))
        self.state = new_pipeline_state()
        self.record = _pipeline_record(cfg, self.sos, self.zi, rate_hz, tool)
        """The compiled kernel's record of this pipeline (its own, unpadded low-pass)."""

    def update(self, w_meas: np.ndarray, eta: np.ndarray, saturated: bool = False,
               contact: bool | None = None) -> FtPipelineOutput:
        """Process one reading ``w_meas`` (6, sensor frame, N and N m) at attitude ``eta``
        (rad, ZYX). A reading that is not finite, or ``saturated``, is a bad sample: it is
        held (the last good one is used) and counted, never passed on. ``eta`` must be 3
        finite angles away from the singularity (ValueError otherwise).

        Parameters
        ----------
        w_meas : ndarray
            The reading ``[f, tau]`` in the sensor frame (6, N and N m); a non-finite
            reading is a bad sample.
        eta : ndarray
            The vehicle's attitude (3, rad, ZYX roll, pitch, yaw), for the tool's weight.
        saturated : bool
            The sensor flagged this reading as saturated (held, counted).
        contact : bool or None
            Whether the tool touches something, for ``contact_detection = "flag"`` (then
            required); None lets the pipeline detect contact from the signal.
        """
        raw = as_vector("w_meas", w_meas, 6, finite=False)
        R = np.empty((3, 3))
        rotation_zyx(as_attitude("eta", eta), R)
        if not isinstance(saturated, bool | np.bool_):
            raise ValueError(f"saturated must be True or False, got {saturated!r}")
        use_flag = self.cfg.contact_detection == "flag"
        if use_flag and contact is None:
            raise ValueError("contact_detection = 'flag' needs the contact flag")
        if contact is not None and not isinstance(contact, bool | np.bool_):
            raise ValueError(f"contact must be True, False or None, got {contact!r}")
        ft_pipeline_step(self.record, raw, bool(saturated), bool(contact), R, self.z,
                         self.state)
        st = self.state
        return FtPipelineOutput(
            raw=st[FTP_RAW:FTP_RAW + 6].copy(), filtered=st[FTP_FILT:FTP_FILT + 6].copy(),
            unbiased=st[FTP_UNB:FTP_UNB + 6].copy(), com=st[FTP_COM:FTP_COM + 6].copy(),
            tip=st[FTP_TIP:FTP_TIP + 6].copy(), bias=st[FTP_BIAS:FTP_BIAS + 6].copy(),
            contact=bool(st[FTP_CONTACT]), bad_samples=int(st[FTP_BAD]),
        )


MAX_SECTIONS = 4
"""Second-order sections of the low-pass in a run's records (order <= 8); unused ones pass
the signal through exactly."""
