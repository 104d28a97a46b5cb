"""What every logged signal is: its unit, frame, meaning and the names of its components.

:data:`SIGNALS` describes each entry of :data:`aphi.sim.log_row.LOG_FIELDS` (a test fails on a
signal without a description, or with the wrong number of components). The Parquet logs carry
it as field metadata (``unit``, ``frame``, ``description``, ``component``) on every column,
and the docs' log schema page is generated from it (``docs/scripts/log_schema.py``).

Frames: ``world`` is NED (x north, y east, z down), ``body`` is FRD at the centre of mass,
``sensor`` is the F/T sensor's frame about its origin ``P_S``, ``euler`` are ZYX roll, pitch,
yaw (rad) and their rates, ``rotor`` the four rotors in allocation order. Columns are named
``NAME`` (one component) or ``NAME_j`` (component ``j``, from 0).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SIGNALS", "Signal", "column_fields"]

XYZ = ("x", "y", "z")
EULER = ("phi", "theta", "psi")
WRENCH = ("f_x", "f_y", "f_z", "tau_x", "tau_y", "tau_z")
WRENCH_UNITS = ("N", "N", "N", "N m", "N m", "N m")
INPUT = ("thrust", "r_x", "r_y", "r_z")
ROTORS = ("rotor_0", "rotor_1", "rotor_2", "rotor_3")
POSE = ("x", "y", "z", "phi", "theta", "psi")
POSE_UNITS = ("m", "m", "m", "rad", "rad", "rad")
RATES_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
ERROR_STATES = tuple(f"{g}_{a}" for g in ("p", "v", "theta", "b_a", "b_g") for a in XYZ)
ERROR_UNITS = ("m",) * 3 + ("m/s",) * 3 + ("rad",) * 3 + ("m/s^2",) * 3 + ("rad/s",) * 3


@dataclass(frozen=True)
class Signal:
    """One logged signal."""

    description: str
    """What it is."""
    unit: str | tuple[str, ...]
    """Its unit (one for every component, or one per component; ``1``: dimensionless)."""
    frame: str = ""
    """The frame of its components (empty for a scalar without one)."""
    components: tuple[str, ...] = ()
    """Names of its components (empty for a scalar)."""

    def unit_of(self, j: int) -> str:
        return self.unit if isinstance(self.unit, str) else self.unit[j]


_IN = ("`[thrust (N), r]`: the thrust along `-z_B` and the rotational part, torque-like "
       "(N m) before the pre-compensation (8)")


def _u(what: str) -> Signal:
    return Signal(f"{what}; {_IN}", ("N", "N m", "N m", "N m"), "body", INPUT)


SIGNALS: dict[str, Signal] = {
    "t": Signal("Time of the control step", "s"),
    "p": Signal("True position of the centre of mass", "m", "world", XYZ),
    "v": Signal("True velocity of the centre of mass", "m/s", "world", XYZ),
    "eta": Signal("True attitude, ZYX Euler angles", "rad", "euler", EULER),
    "eta_dot": Signal("True Euler-angle rates", "rad/s", "euler", EULER),
    "omega": Signal("True angular velocity", "rad/s", "body", XYZ),
    "u": Signal("The physical input the controller sends: thrust along `-z_B` and the body "
                "torque after the pre-compensation (8)", ("N", "N m", "N m", "N m"), "body",
                ("thrust", "tau_x", "tau_y", "tau_z")),
    "u_es": _u("Energy-shaping part of the IDA-PBC input (20)"),
    "u_di": _u("Damping-injection part (24)"),
    "u_w": _u("Wrench-compensation part (27)"),
    "u_o": _u("The tracker's part (thrust and attitude command)"),
    "u_i": _u("The IDA-PBC input (29), the sum of the four parts"),
    "eta_star": Signal("Attitude set point from the tracker", "rad", "euler", EULER),
    "p_d": Signal("Position reference", "m", "world", XYZ),
    "v_d": Signal("Velocity reference", "m/s", "world", XYZ),
    "w_ext": Signal("True external wrench at the centre of mass: force in the world frame, "
                    "torque in the body frame", WRENCH_UNITS, "world force, body torque",
                    WRENCH),
    "w_ctrl": Signal("The external wrench the controller used (its wrench source)",
                     WRENCH_UNITS, "world force, body torque", WRENCH),
    "H_d": Signal("Desired Hamiltonian (stored energy of the target system, Prop. 2)", "J"),
    "E_in": Signal("Energy supplied through the ports of Proposition 2 (the external wrench "
                   "and the tracker's input) along the true motion, cumulative", "J"),
    "E_diss": Signal("Energy dissipated by the target system's damping, cumulative", "J"),
    "E_abs": Signal("Absolute supplied energy, cumulative integral of `|P_in|`", "J"),
    "W_ref": Signal("Work of the moving set point on `H_d`, cumulative", "J"),
    "P_in": Signal("Port power of the external wrench", "W"),
    "P_diss": Signal("Dissipated power", "W"),
    "q_meas": Signal("The pose the controller and the observers saw (noisy or estimated)",
                     POSE_UNITS, "world position, euler angles", POSE),
    "q_dot_meas": Signal("The rates the controller and the observers saw", RATES_UNITS,
                         "world velocity, euler rates",
                         ("v_x", "v_y", "v_z", "phi_dot", "theta_dot", "psi_dot")),
    "w_tip": Signal("True wrench at the tool tip", WRENCH_UNITS, "world", WRENCH),
    "ft_raw": Signal("F/T sensor reading, raw (noise, offset, drift)", WRENCH_UNITS,
                     "sensor", WRENCH),
    "ft_filtered": Signal("F/T reading after the low-pass", WRENCH_UNITS, "sensor", WRENCH),
    "ft_unbiased": Signal("F/T reading after the bias removal", WRENCH_UNITS, "sensor",
                          WRENCH),
    "ft_com": Signal("The pipeline's wrench at the centre of mass (what the controller gets "
                     "from the sensor)", WRENCH_UNITS, "world force, body torque", WRENCH),
    "ft_tip": Signal("The pipeline's wrench at the tool tip", WRENCH_UNITS, "world", WRENCH),
    "ft_contact": Signal("The pipeline's contact flag (1 in contact)", "1"),
    "ft_bad_samples": Signal("Non-finite or saturated F/T samples, cumulative", "1"),
    "w_observer": Signal("Lyapunov wrench observer's estimate (63)-(64)", WRENCH_UNITS,
                         "world force, body torque", WRENCH),
    "w_momentum": Signal("Momentum observer's estimate", WRENCH_UNITS,
                         "world force, body torque", WRENCH),
    "f_contact": Signal("Contact force on the tool tip", "N", "world", XYZ),
    "f_normal": Signal("Normal contact force", "N"),
    "penetration": Signal("Penetration of the tip into the surface (> 0 in contact)", "m"),
    "f_press": Signal("The tracker's pressing force", "N"),
    "u_actual": Signal("The input the rotors produce (`= u` without the rotor model)",
                       ("N", "N m", "N m", "N m"), "body",
                       ("thrust", "tau_x", "tau_y", "tau_z")),
    "rotor_speed": Signal("Rotor speeds", "rad/s", "rotor", ROTORS),
    "saturation": Signal("The allocation's saturation flags: 1 yaw, 2 roll/pitch reduced, "
                         "4 thrust clipped (a sum)", "1"),
    "imu": Signal("IMU sample: specific force and angular rate (estimated state only; NaN "
                  "otherwise)", ("m/s^2",) * 3 + ("rad/s",) * 3, "body",
                  ("a_x", "a_y", "a_z", "w_x", "w_y", "w_z")),
    "est_omega": Signal("The filter's angular velocity", "rad/s", "body", XYZ),
    "est_bias": Signal("The filter's IMU biases", ("m/s^2",) * 3 + ("rad/s",) * 3, "body",
                       ("b_a_x", "b_a_y", "b_a_z", "b_g_x", "b_g_y", "b_g_z")),
    "est_sigma": Signal("Standard deviations of the filter's 15 error states", ERROR_UNITS,
                        "world p, v; body theta, biases", ERROR_STATES),
    "est_nees": Signal("The filter's NEES against the true state (chi-square, 15 dof)", "1"),
    "est_nis": Signal("NIS of a pose fused at this step (6 dof; NaN when none)", "1"),
    "mocap_age": Signal("Age of the newest fused motion-capture pose", "s"),
    "omega_des": Signal("Rotor speeds of the IDA-PBC input (rotor model)", "rad/s", "rotor",
                        ROTORS),
    "omega_cmd": Signal("Rotor speeds commanded (after the lag compensation)", "rad/s",
                        "rotor", ROTORS),
    "rotor_speed_fb": Signal("Rotor speeds the compensation fed back (telemetry or the "
                             "controller's model; NaN without compensation)", "rad/s",
                             "rotor", ROTORS),
    "E_act": Signal("Work of the actuator port (the rotors' deviation from the IDA-PBC "
                    "input), cumulative", "J"),
    "P_act": Signal("Power of the actuator port", "W"),
    "impedance_blend": Signal("Blend of the variable impedance's gains (0 free flight, 1 "
                              "contact)", "1"),
    "contact_detected": Signal("The variable impedance's contact flag", "1"),
    "N_diag": Signal("Diagonal of the current desired inertia `N`", "kg m^2", "euler",
                     EULER),
    "W_switch": Signal("Work of switching `N` on the true state, cumulative", "J"),
    "tank_J": Signal("Energy tank's level", "J"),
    "tank_paid_J": Signal("Energy the tank paid for switching, cumulative", "J"),
    "tank_refunded_J": Signal("Energy returned to the tank by switching, cumulative", "J"),
    "tank_spilled_J": Signal("Energy the full tank could not store, cumulative", "J"),
    "tank_harvested_J": Signal("Dissipated energy stored in the tank, cumulative", "J"),
    "ft_fault": Signal("Kind of the injected F/T fault at the last sample (0 none, 1 stuck, "
                       "2 NaN, 3 dropout, 4 saturation, 5 bias jump)", "1"),
    "ft_healthy": Signal("The F/T health monitor's flag (NaN without the fallback)", "1"),
    "wrench_fallback": Signal("1 while the controller used the observer's wrench (NaN "
                              "without the fallback)", "1"),
    "ft_fallback_transitions": Signal("Switches between the sensor and the observer, "
                                      "cumulative", "1"),
    "rotor_effectiveness": Signal("The controller's estimate of each rotor's effectiveness "
                                  "(NaN without the estimation)", "1", "rotor", ROTORS),
    "tank_actuator_paid_J": Signal("Actuator-port work the tank paid, cumulative", "J"),
    "tank_actuator_refunded_J": Signal("Actuator-port work returned to the tank, cumulative",
                                       "J"),
    "tank_actuator_unpaid_J": Signal("Actuator-port work the tank could not pay, "
                                     "cumulative", "J"),
}
"""Every logged signal, by name (the order of :data:`aphi.sim.log_row.LOG_FIELDS`)."""


def column_fields(name: str, width: int) -> list[tuple[str, dict[str, str]]]:
    """The Parquet columns of signal ``name`` with their metadata: ``(column, {unit, frame,
    description, signal, component})``."""
    sig = SIGNALS[name]
    if width == 1:
        return [(name, {"unit": sig.unit_of(0), "frame": sig.frame,
                        "description": sig.description, "signal": name, "component": ""})]
    return [(f"{name}_{j}", {"unit": sig.unit_of(j), "frame": sig.frame,
                             "description": sig.description, "signal": name,
                             "component": sig.components[j]}) for j in range(width)]
