"""The demonstrator: the mission time law and the unicycle model driven by the Kanayama tracker."""

from __future__ import annotations

import math

import numpy as np

from planner.scenarios.tracks.geometry import CoursePath
from planner.scenarios.tracks.settings import VehicleSettings


def time_law(total_length_m: float, vehicle: VehicleSettings,
             times: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Reference arc length and speed of a mission: accelerate, cruise, stop at the end.

    Speed ``v_c sigma(t / T_a)`` while accelerating, ``v_c`` cruising,
    ``v_c (1 - sigma((t - t_d) / T_d))`` stopping, with ``sigma(u) = 3u^2 - 2u^3``.

    Parameters
    ----------
    total_length_m : mission length S (m).
    times : (T,) seconds.

    Returns
    -------
    arc_length : (T,) m, clipped to S after the end.
    speed : (T,) m/s.
    duration_s : the time the reference reaches S.
    """
    v_c, t_a, t_d = vehicle.cruise_speed, vehicle.accel_time_s, vehicle.decel_time_s
    ramps = v_c * (t_a + t_d) / 2.0
    if total_length_m < ramps:
        raise ValueError(f"mission: {total_length_m:.2f} m is too short to accelerate and stop "
                         f"({ramps:.2f} m needed)")
    cruise = (total_length_m - ramps) / v_c
    decel_start = t_a + cruise
    duration = decel_start + t_d
    t = np.asarray(times, dtype=float)
    s = np.empty_like(t)
    v = np.empty_like(t)
    u = np.clip(t / t_a, 0.0, 1.0)
    accel = t < t_a
    s[accel] = v_c * t_a * (u[accel] ** 3 - u[accel] ** 4 / 2.0)
    v[accel] = v_c * (3 * u[accel] ** 2 - 2 * u[accel] ** 3)
    cruising = (t >= t_a) & (t < decel_start)
    s[cruising] = v_c * t_a / 2.0 + v_c * (t[cruising] - t_a)
    v[cruising] = v_c
    stopping = t >= decel_start
    w = np.clip((t[stopping] - decel_start) / t_d, 0.0, 1.0)
    s[stopping] = v_c * t_a / 2.0 + v_c * cruise + v_c * t_d * (w - w**3 + w**4 / 2.0)
    v[stopping] = v_c * (1.0 - (3 * w**2 - 2 * w**3))
    return np.minimum(s, total_length_m), v, duration


def simulate_missions(
    paths: list[CoursePath], vehicle: VehicleSettings
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Drive the vehicle model along each path with the tracking controller (all at once).

    Parameters
    ----------
    paths : one :class:`CoursePath` per mission (all courses chained).

    Returns
    -------
    per mission ``(times (T_m,), positions (T_m, 3), reference_arc_length (T_m,))`` sampled at
    ``sim_dt_s``, until the reference has stopped at the end.
    """
    dt = vehicle.sim_dt_s
    durations = [time_law(p.length, vehicle, np.zeros(1))[2] for p in paths]
    counts = [int(math.ceil(d / dt)) + 1 for d in durations]
    n_steps = max(counts)
    times = np.arange(n_steps) * dt
    n_missions = len(paths)
    ref_pose = np.empty((n_steps, n_missions, 3))
    ref_speed = np.empty((n_steps, n_missions))
    ref_rate = np.empty((n_steps, n_missions))
    arc = np.empty((n_steps, n_missions))
    for m, path in enumerate(paths):
        s, v, _ = time_law(path.length, vehicle, times)
        arc[:, m] = s
        ref_pose[:, m] = path.poses(s)
        ref_speed[:, m] = v
        ref_rate[:, m] = path.curvature(s) * v
    k_x, k_y, k_h = vehicle.tracker_gains
    lag = vehicle.yaw_rate_time_constant_s

    def dynamics(state: np.ndarray, speed: np.ndarray, rate_cmd: np.ndarray) -> np.ndarray:
        heading, rate = state[:, 2], state[:, 3]
        rate_dot = (rate_cmd - rate) / lag if lag > 0 else np.zeros_like(rate)
        return np.column_stack([speed * np.cos(heading), speed * np.sin(heading),
                                rate if lag > 0 else rate_cmd, rate_dot])

    state = np.zeros((n_missions, 4))
    state[:, :3] = ref_pose[0]
    out = np.empty((n_steps, n_missions, 3))
    for k in range(n_steps):
        out[k] = state[:, :3]
        if k == n_steps - 1:
            break
        dx = ref_pose[k, :, 0] - state[:, 0]
        dy = ref_pose[k, :, 1] - state[:, 1]
        cos, sin = np.cos(state[:, 2]), np.sin(state[:, 2])
        e_x, e_y = cos * dx + sin * dy, -sin * dx + cos * dy
        e_h = ref_pose[k, :, 2] - state[:, 2]
        speed = ref_speed[k] * np.cos(e_h) + k_x * e_x
        rate_cmd = ref_rate[k] + ref_speed[k] * (k_y * e_y + k_h * np.sin(e_h))
        rate_cmd = np.clip(rate_cmd, -vehicle.max_yaw_rate, vehicle.max_yaw_rate)
        k1 = dynamics(state, speed, rate_cmd)
        k2 = dynamics(state + 0.5 * dt * k1, speed, rate_cmd)
        k3 = dynamics(state + 0.5 * dt * k2, speed, rate_cmd)
        k4 = dynamics(state + dt * k3, speed, rate_cmd)
        state = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if lag == 0:
            state[:, 3] = rate_cmd
    return [(times[:count].copy(), out[:count, m].copy(), arc[:count, m].copy())
            for m, count in enumerate(counts)]

