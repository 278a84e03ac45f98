"""Quadrotor dynamics, rotor model, controller and wind checked against analytic facts."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from sim.assets import AssetBuilder
from sim.control import GRAVITY, ControllerGains, VelocitySetpoint
from sim.quadrotor import (
    Quadrotor,
    QuadrotorParams,
    enu_to_ned,
    euler_ned_from_rotation,
    ned_to_enu,
    rotation_from_quaternion,
)
from sim.wind import WindConfig, WindModel

HZ = 240
DT = 1.0 / HZ
DEFAULT = QuadrotorParams()
NO_DRAG = QuadrotorParams(drag_coeff=(0.0, 0.0, 0.0))


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=cid)
    p.setPhysicsEngineParameter(fixedTimeStep=DT, numSubSteps=0, physicsClientId=cid)
    yield cid
    p.disconnect(cid)


def make_quad(client, params=DEFAULT, start=(0.0, 0.0, 50.0), yaw_ned=0.0):
    with tempfile.TemporaryDirectory() as folder:
        quad = Quadrotor(client, params, ControllerGains(), DT, AssetBuilder(client, Path(folder)))
    quad.reset(start, yaw_ned)
    return quad


def simulate(quad, seconds, wind=None):
    """Step the quad alone; return the list of states after each step."""
    states = []
    for _ in range(round(seconds * HZ)):
        quad.apply_forces(np.zeros(3) if wind is None else wind.step())
        p.stepSimulation(physicsClientId=quad.client)
        states.append(quad.state())
    return states


def step_metrics(values, target, band=0.05):
    """Overshoot fraction and 5 % settling time of a step response sampled at HZ."""
    values = np.asarray(values)
    overshoot = (values.max() - target) / target
    outside = np.nonzero(np.abs(values - target) > band * abs(target))[0]
    settle = 0.0 if outside.size == 0 else (outside[-1] + 1) * DT
    return overshoot, settle


def test_hover_holds_altitude_in_gusty_wind(client):
    quad = make_quad(client)
    wind = WindModel(WindConfig(mean_mps=(3.0, 0.0, 0.0), gust_sigma_mps=(1.0, 1.0, 0.5)), DT,
                     np.random.default_rng(7))
    z = np.array([s.position[2] for s in simulate(quad, 5.0, wind)])
    assert np.max(np.abs(z - 50.0)) < 0.05


@pytest.mark.parametrize(
    ("yaw_ned", "setpoint", "axis", "target"),
    [
        (0.0, VelocitySetpoint(vx_forward=2.0), 1, 2.0),          # heading north: +y ENU
        (math.pi / 2, VelocitySetpoint(vx_forward=2.0), 0, 2.0),  # heading east: +x ENU
        (0.0, VelocitySetpoint(vy_right=2.0), 0, 2.0),            # north, right = east
        (math.pi / 2, VelocitySetpoint(vy_right=2.0), 1, -2.0),   # east, right = south
    ],
)
def test_velocity_step_settles_in_body_yaw_frame(client, yaw_ned, setpoint, axis, target):
    quad = make_quad(client, yaw_ned=yaw_ned)
    quad.set_velocity_setpoint(setpoint)
    states = simulate(quad, 4.0)
    v = np.array([s.velocity[axis] for s in states]) * np.sign(target)
    overshoot, settle = step_metrics(v, abs(target))
    assert overshoot < 0.20
    assert settle < 2.0
    other = np.array([s.velocity[1 - axis] for s in states[-HZ:]])
    assert np.max(np.abs(other)) < 0.05


def test_vz_down_descends(client):
    quad = make_quad(client)
    quad.set_velocity_setpoint(VelocitySetpoint(vz_down=1.0))
    states = simulate(quad, 3.0)
    assert states[-1].velocity[2] == pytest.approx(-1.0, abs=0.03)
    assert states[-1].position[2] < 50.0 - 1.5


def test_yaw_rate_tracking_is_clockwise_positive(client):
    quad = make_quad(client)
    quad.set_velocity_setpoint(VelocitySetpoint(yaw_rate=0.5))
    states = simulate(quad, 3.0)
    r = np.array([s.body_rates[2] for s in states[-HZ:]])
    assert np.mean(r) == pytest.approx(0.5, rel=0.03)
    # NED heading grows (clockwise from north), ENU yaw falls: seen from above, clockwise.
    yaw_ned_last = np.unwrap([s.euler[2] for s in states[-HZ:]])
    assert yaw_ned_last[-1] - yaw_ned_last[0] == pytest.approx(0.5 * (HZ - 1) * DT, rel=0.03)
    forward = states[-1].rotation[:, 0]
    assert math.atan2(forward[1], forward[0]) < math.pi / 2  # turned from north towards east
    assert np.linalg.norm(states[-1].velocity) < 0.05


def test_cut_thrust_falls_as_free_fall_with_motor_lag(client):
    quad = make_quad(client, NO_DRAG)
    quad.cut_thrust()
    t = 1.0
    states = simulate(quad, t)
    tau2 = NO_DRAG.motor_tau_s / 2  # thrust ~ w^2 decays twice as fast as w
    speed = GRAVITY * t - GRAVITY * tau2 * (1 - math.exp(-t / tau2))
    drop = 0.5 * GRAVITY * t**2 - GRAVITY * tau2 * (t - tau2 * (1 - math.exp(-t / tau2)))
    assert -states[-1].velocity[2] == pytest.approx(speed, rel=2e-3)
    # PyBullet's semi-implicit Euler adds g t dt / 2 to the drop (0.4 % here).
    assert 50.0 - states[-1].position[2] == pytest.approx(drop, rel=0.01)
    assert states[-1].motor_speeds.max() < 1e-3 * NO_DRAG.hover_omega_rad_s


def test_quadratic_drag_gives_tanh_fall(client):
    params = QuadrotorParams(motor_tau_s=1e-3)
    quad = make_quad(client, params, start=(0.0, 0.0, 200.0))
    quad.cut_thrust()
    t = 3.0
    states = simulate(quad, t)
    v_term = math.sqrt(params.mass_kg * GRAVITY / params.drag_coeff[2])
    assert -states[-1].velocity[2] == pytest.approx(v_term * math.tanh(GRAVITY * t / v_term),
                                                    rel=0.01)


def test_rotor_thrust_is_kf_omega_squared(client):
    quad = make_quad(client, NO_DRAG)
    omega = math.sqrt(2.0 * NO_DRAG.mass_kg * GRAVITY / (4.0 * NO_DRAG.k_f))  # 2 g total
    quad.set_motor_commands(np.full(4, omega))
    states = simulate(quad, 0.6)
    v0, v1 = states[-HZ // 4 - 1].velocity[2], states[-1].velocity[2]
    assert (v1 - v0) / (HZ // 4 * DT) == pytest.approx(GRAVITY, rel=0.01)


def test_ccw_rotors_faster_yaw_body_clockwise(client):
    params = NO_DRAG
    quad = make_quad(client, params)
    w_h = params.hover_omega_rad_s
    dw2 = 0.1 * w_h**2
    cmd = np.sqrt(w_h**2 + np.array([dw2, dw2, -dw2, -dw2]))  # CCW 0,1 up; CW 2,3 down
    quad.motor_speeds = cmd.copy()
    quad.set_motor_commands(cmd)
    states = simulate(quad, 0.2)
    alpha = (states[-1].body_rates[2] - states[0].body_rates[2]) / ((len(states) - 1) * DT)
    expected = 4.0 * params.k_m * dw2 / params.inertia_kg_m2[2]  # FRD r, clockwise positive
    assert alpha == pytest.approx(expected, rel=0.02)
    assert states[-1].position[2] == pytest.approx(50.0, abs=1e-3)  # total thrust unchanged


def test_left_rotors_faster_roll_right_wing_down(client):
    params = NO_DRAG
    quad = make_quad(client, params)
    w_h = params.hover_omega_rad_s
    dw2 = 0.02 * w_h**2
    cmd = np.sqrt(w_h**2 + np.array([-dw2, dw2, dw2, -dw2]))  # rotors 1, 2 are on the left
    quad.motor_speeds = cmd.copy()
    quad.set_motor_commands(cmd)
    states = simulate(quad, 0.1)
    arm_y = params.arm_length_m / math.sqrt(2)
    expected = 4.0 * arm_y * params.k_f * dw2 / params.inertia_kg_m2[0]
    alpha = (states[-1].body_rates[0] - states[0].body_rates[0]) / ((len(states) - 1) * DT)
    assert alpha == pytest.approx(expected, rel=0.02)
    assert states[-1].euler[0] > 0.0


def test_frame_conversions():
    assert np.allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert np.allclose(ned_to_enu(enu_to_ned([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])
    # Body x towards east (ENU yaw 0) is NED heading +90 degrees.
    assert euler_ned_from_rotation(np.eye(3))[2] == pytest.approx(math.pi / 2)
    # Nose up: rotate FLU about +y (left) by -0.2 rad -> FRD pitch +0.2.
    quat = p.getQuaternionFromEuler([0.0, -0.2, math.pi / 2])
    roll, pitch, yaw = euler_ned_from_rotation(rotation_from_quaternion(quat))
    assert (roll, pitch, yaw) == pytest.approx((0.0, 0.2, 0.0), abs=1e-9)
    # Right wing down: rotate FLU about +x (forward) by +0.3 rad -> FRD roll +0.3.
    quat = p.getQuaternionFromEuler([0.3, 0.0, math.pi / 2])
    assert euler_ned_from_rotation(rotation_from_quaternion(quat))[0] == pytest.approx(0.3)


def test_reset_heading_roundtrip(client):
    quad = make_quad(client, yaw_ned=-2.5)
    state = quad.state()
    assert state.euler[2] == pytest.approx(-2.5)
    assert np.allclose(state.euler[:2], 0.0)


def test_same_seed_same_trajectory(client):
    def run(seed):
        quad = make_quad(client)
        gusts = WindConfig(gust_sigma_mps=(1.0, 1.0, 0.3))
        wind = WindModel(gusts, DT, np.random.default_rng(seed))
        quad.set_velocity_setpoint(VelocitySetpoint(vx_forward=3.0, yaw_rate=0.2))
        return np.array([s.position for s in simulate(quad, 1.0, wind)])

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_wind_gust_statistics():
    cfg = WindConfig(mean_mps=(2.0, -1.0, 0.0), gust_sigma_mps=(1.5, 0.5, 0.0),
                     length_scale_m=20.0, reference_speed_mps=10.0)
    dt = 0.05
    wind = WindModel(cfg, dt, np.random.default_rng(0))
    samples = np.array([wind.step() for _ in range(40_000)])
    assert np.allclose(samples.mean(axis=0), cfg.mean_mps, atol=0.1)
    assert samples.std(axis=0) == pytest.approx((1.5, 0.5, 0.0), abs=0.06)
    lag = round(cfg.correlation_time_s / dt)
    g = samples[:, 0] - samples[:, 0].mean()
    rho = np.dot(g[:-lag], g[lag:]) / np.dot(g, g)
    assert rho == pytest.approx(math.exp(-1.0), abs=0.06)


@pytest.mark.parametrize(
    ("factory", "field", "value"),
    [
        (lambda: QuadrotorParams(mass_kg=-1.0), "mass_kg", "-1.0"),
        (lambda: QuadrotorParams(inertia_kg_m2=(0.01, 0.0, 0.02)), "inertia_kg_m2", "0.0"),
        # hover sqrt(10 g / (4 k_f)) = 1373.3 rad/s > omega_max 800
        (lambda: QuadrotorParams(mass_kg=10.0), r"QuadrotorParams\.mass_kg must be .*hover "
         r"rotor speed .*1373\.3 rad/s", "got 10.0"),
        (lambda: ControllerGains(max_tilt_rad=2.0), "max_tilt_rad", "2.0"),
        (lambda: VelocitySetpoint(vx_forward=float("nan")), "vx_forward", "nan"),
        (lambda: WindConfig(gust_sigma_mps=(1.0, -1.0, 0.0)), "gust_sigma_mps", "-1.0"),
        (lambda: WindConfig(length_scale_m=0.0), "length_scale_m", "0.0"),
    ],
)
def test_invalid_parameters_name_field_and_value(factory, field, value):
    with pytest.raises(ValueError, match=field) as info:
        factory()
    assert value in str(info.value)


def test_setpoint_type_checked(client):
    quad = make_quad(client)
    with pytest.raises(TypeError, match="VelocitySetpoint"):
        quad.set_velocity_setpoint((1.0, 0.0, 0.0, 0.0))


@pytest.mark.parametrize("yaw_enu", [0.0, 0.7, -2.0, math.pi])
def test_setpoint_from_world_roundtrip(yaw_enu):
    v = np.array([1.5, -2.0, 0.5])
    sp = VelocitySetpoint.from_world(v, yaw_enu, yaw_rate=0.2)
    assert sp.world_velocity(yaw_enu) == pytest.approx(v)
    assert sp.vz_down == pytest.approx(-0.5) and sp.yaw_rate == 0.2


def make_limited_quad(client, **limits):
    with tempfile.TemporaryDirectory() as folder:
        quad = Quadrotor(client, DEFAULT, ControllerGains(**limits), DT,
                         AssetBuilder(client, Path(folder)))
    quad.reset((0.0, 0.0, 50.0), 0.0)
    return quad


def test_speed_limit_flies_a_faster_setpoint_at_the_limit_in_its_direction(client):
    quad = make_limited_quad(client, max_speed_xy_mps=4.0)
    # heading north: forward = +y ENU, right = +x ENU; asked 10 m/s at atan2(8, 6).
    quad.set_velocity_setpoint(VelocitySetpoint(vx_forward=8.0, vy_right=6.0))
    states = simulate(quad, 6.0)
    v = states[-1].velocity
    assert v[0] == pytest.approx(4.0 * 0.6, abs=0.05)
    assert v[1] == pytest.approx(4.0 * 0.8, abs=0.05)
    assert max(math.hypot(s.velocity[0], s.velocity[1]) for s in states) < 4.0 * 1.2


def test_horizontal_accel_limit_bounds_the_speed_ramp(client):
    quad = make_limited_quad(client, max_accel_xy_mps2=1.5)
    quad.set_velocity_setpoint(VelocitySetpoint(vx_forward=10.0))
    states = simulate(quad, 2.0)
    # commanded acceleration <= 1.5 m/s^2 (drag only slows it): v(2 s) <= 3 m/s; the
    # attitude loop needs a few tenths of a second to lean, so it is not far below.
    assert states[-1].velocity[1] <= 1.5 * 2.0 + 1e-6
    assert states[-1].velocity[1] > 1.5 * (2.0 - 0.4)


def test_lean_limit_bounds_the_tilt_while_accelerating(client):
    quad = make_limited_quad(client, max_tilt_rad=0.2)
    quad.set_velocity_setpoint(VelocitySetpoint(vx_forward=15.0))
    states = simulate(quad, 3.0)
    tilt = np.array([math.acos(min(1.0, s.rotation[2, 2])) for s in states])
    assert tilt.max() < 0.2 + 0.03       # attitude-loop overshoot only
    assert np.median(tilt[HZ:]) > 0.2 - 0.03  # it leans at the limit while accelerating


def test_limited_gains_keep_the_tighter_limit():
    gains = ControllerGains(max_tilt_rad=0.5, max_speed_xy_mps=12.0)
    tight = gains.limited(speed_mps=8.0, accel_mps2=2.5, lean_rad=0.7)
    assert (tight.max_speed_xy_mps, tight.max_accel_xy_mps2, tight.max_tilt_rad) == \
        (8.0, 2.5, 0.5)
    assert gains.limited() == gains
    with pytest.raises(ValueError, match="max_speed_xy_mps"):
        ControllerGains(max_speed_xy_mps=0.0)
