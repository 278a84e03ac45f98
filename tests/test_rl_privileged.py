"""The privileged (fast) mode, the tracker-error model and its fit, the controller interface."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats
from test_envs_loop import straight_car_config

from envs.controller import (
    Controller,
    PolicyController,
    ServoController,
    ServoResidual,
    run_episode,
)
from envs.night_pursuit import NightPursuitEnv
from envs.privileged import PrivilegedLoop
from envs.tracker_model import (
    DEFAULT_PARAMETERS,
    ErrorSample,
    ModelTracker,
    TrackerErrorModel,
    centre_offset,
    error_residuals,
    fit_error_model,
    fit_with_errors,
    image_motion,
)

SMALL = (64, 48)
#: The image of the model-only tests, pixels (half-diagonal 100 px).
IMAGE = (160, 120)


def exact_model() -> TrackerErrorModel:
    return TrackerErrorModel(noise_scale=0.0, confidence_held=(0.25, 0.4))


def test_zero_noise_observation_is_the_ground_truth_box():
    config = replace(straight_car_config(), duration_s=1.0)
    env = NightPursuitEnv(config, observation_source="model", error_model=exact_model())
    try:
        obs, info = env.reset(seed=2)
        w, h = env.loop.width, env.loop.height
        for _ in range(20):
            obs, _, _, _, info = env.step(env.servo_action())
            x, y, bw, bh = info["truth_box"]
            expected = np.array([x / w, y / h, bw / w, bh / h], np.float32)
            assert np.array_equal(obs["box"], expected)
            assert obs["confidence"][0] == np.float32(math.exp(0.25))
            assert info["iou"] == pytest.approx(1.0)
            assert obs["status"] == 0
            assert env.last_step.image.shape == (0, 0, 3)  # no frame rendered
    finally:
        env.close()


def test_privileged_mode_flies_the_same_dynamics_as_the_full_loop():
    # the agent drives the gimbal, so the track cannot feed back: same actions, same world.
    # The privileged drone is flown by envs.drone_kernel, the full loop's by PyBullet: the
    # same arithmetic up to round-off (test_drone_kernel bounds it over 10 s), so the
    # positions agree to a nanometre and the projected boxes to a millionth of a pixel.
    config = replace(straight_car_config(), duration_s=2.0)
    actions = np.random.default_rng(4).uniform(-0.6, 0.6, (25, 6)).astype(np.float32)
    states = []
    for source in ("tracker", "model"):
        env = NightPursuitEnv(config, resolution=SMALL, agent_gimbal=True,
                              observation_source=source)
        try:
            env.reset(seed=5)
            run = []
            for action in actions:
                obs, *_ = env.step(action)
                run.append((env.last_step.drone.position.copy(), obs["gimbal"].copy(),
                            env.last_step.truth.distance_m, env.last_step.truth.centre_px,
                            env.last_step.truth.projected_box))
            states.append(run)
        finally:
            env.close()
    for full, fast in zip(*states, strict=True):
        assert np.allclose(full[0], fast[0], rtol=0.0, atol=1e-9)
        assert np.array_equal(full[1], fast[1])
        assert full[2] == pytest.approx(fast[2], rel=0.0, abs=1e-9)
        assert np.allclose(full[3], fast[3], rtol=0.0, atol=1e-6)
        assert np.allclose(full[4], fast[4], rtol=0.0, atol=1e-6)


def test_dropout_rate_is_within_binomial_bounds():
    model = TrackerErrorModel(dropout_prob=0.2, loss_logit=(-60.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    tracker = ModelTracker(model, seed=11, image_size=IMAGE)
    box = np.array([40.0, 30.0, 20.0, 16.0])
    tracker.init(box)
    n = 4000
    drops = sum(tracker.update(box, 1.0, 5.0, []).confidence == 0.0 for _ in range(n))
    low, high = stats.binom.ppf([1e-4, 1 - 1e-4], n, 0.2)
    assert low <= drops <= high
    assert not tracker.lost  # hazard sigmoid(-60): never lost


def test_same_seed_same_track_other_seed_other_track():
    model = TrackerErrorModel()
    box = np.array([40.0, 30.0, 20.0, 16.0])

    def run(seed):
        tracker = ModelTracker(model, seed, IMAGE)
        tracker.init(box)
        return [tracker.update(box, 0.8, 2.0, []).box for _ in range(50)]

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def synthetic_sample(model: TrackerErrorModel, episodes: int, frames: int) -> ErrorSample:
    """Frames of ``model`` on targets of varied size, light, motion and offset.

    Each episode's target circles the image centre (radius up to 60 px, up to 0.15
    rad per frame), so its image motion and its offset from the centre vary from
    episode to episode as a controller would make them; the truth is known.
    """
    rng = np.random.default_rng(0)
    columns: dict[str, list] = {k: [] for k in ("episode", "vis", "track", "conf", "lux",
                                                "visibility", "motion", "offset")}
    for e in range(episodes):
        tracker = ModelTracker(model, seed=e, image_size=IMAGE)
        side0, lux = rng.uniform(6.0, 40.0), float(np.exp(rng.uniform(-3, 4)))
        radius, omega = rng.uniform(0.0, 60.0), rng.uniform(0.0, 0.15)
        previous = np.array([80.0 + radius - 0.5 * side0, 60.0 - 0.5 * side0, side0, side0])
        tracker.init(previous)
        for t in range(1, frames + 1):
            side = side0 * (1.0 + 0.3 * math.sin(0.01 * t + e))
            cx, cy = 80.0 + radius * math.cos(omega * t), 60.0 + radius * math.sin(omega * t)
            truth = np.array([cx - 0.5 * side, cy - 0.5 * side, side, side])
            result = tracker.update(truth, 1.0, lux, [])
            for key, value in (("episode", e), ("vis", truth), ("track", result.box),
                               ("conf", result.confidence), ("lux", lux),
                               ("visibility", 1.0), ("motion", image_motion(previous, truth)),
                               ("offset", centre_offset(truth, *IMAGE))):
                columns[key].append(value)
            previous = truth
    vis, track = np.array(columns["vis"]), np.array(columns["track"])
    from adtrack.eval.metrics import iou

    n = len(vis)
    return ErrorSample(
        episode=np.array(columns["episode"]), visible_box=vis, projected_box=vis / 1.0,
        visibility=np.array(columns["visibility"]), lux=np.array(columns["lux"]),
        track_box=track, confidence=np.array(columns["conf"]), iou=iou(track, vis),
        distractor_iou=np.zeros(n), distractor_visible=np.zeros(n, bool),
        motion=np.array(columns["motion"]), offset=np.array(columns["offset"]))


def test_fit_recovers_known_parameters_from_synthetic_data():
    truth = TrackerErrorModel(centre_log_sigma=(-2.0, -0.4, -0.1, 0.5), centre_rho=0.7,
                              size_mean=-0.05, size_sigma=0.08, size_rho=0.8,
                              loss_logit=(-1.0, -0.6, -0.2, 0.0, 1.0, 1.0), recover_prob=0.1,
                              dropout_prob=0.03, confidence_held=(-0.1, 0.3),
                              confidence_lost=(-0.9, 0.5))
    sample = synthetic_sample(truth, episodes=100, frames=400)
    assert np.ptp(sample.motion) > 0.5 and np.ptp(sample.offset) > 0.4  # the design varies
    # the model's own states have no minimum duration: fit them frame by frame
    fitted, errors = fit_with_errors(sample, min_loss_s=0.0)
    assert fitted.centre_log_sigma == pytest.approx(truth.centre_log_sigma, abs=0.08)
    assert fitted.centre_rho == pytest.approx(0.7, abs=0.05)
    assert fitted.size_mean == pytest.approx(-0.05, abs=0.01)
    assert fitted.size_sigma == pytest.approx(0.08, rel=0.1)
    assert fitted.dropout_prob == pytest.approx(0.03, abs=0.01)
    # measured from IoU: a circling target passing over a lost box also counts as regained
    assert 0.1 <= fitted.recover_prob <= 0.16
    assert fitted.confidence_held == pytest.approx((-0.1, 0.3), abs=0.03)
    assert fitted.confidence_lost == pytest.approx((-0.9, 0.5), abs=0.05)
    # the controllable hazard coefficients: within 3 standard errors, told from 0
    for index in (4, 5):
        estimate, se = fitted.loss_logit[index], errors["loss_logit"][index]
        assert abs(estimate - truth.loss_logit[index]) < 3.0 * se < truth.loss_logit[index]
    # the centre noise's motion term (its standard error takes correlated frames as
    # independent, and the largest errors, IoU < 0.1, are counted lost, so only a bound)
    assert fitted.centre_log_sigma[3] == pytest.approx(0.5, abs=0.1)
    assert errors["centre_log_sigma"][3] < 0.05
    # hazard: the fitted curve matches the true one over the covariates seen (to 50 %:
    # held and lost come from the IoU, and a large centre error of a fast target
    # sometimes reads as an onset)
    for side, lux, motion, offset in ((8.0, 0.1, 0.05, 0.1), (20.0, 3.0, 0.3, 0.3),
                                      (30.0, 40.0, 0.6, 0.5)):
        assert float(fitted.loss_hazard(side, lux, 1.0, motion, offset)) == pytest.approx(
            float(truth.loss_hazard(side, lux, 1.0, motion, offset)), rel=0.5)


def test_hazard_and_covariates_by_hand():
    model = TrackerErrorModel(loss_logit=(-2.0, 0.5, -0.1, 1.0, 2.0, -1.0),
                              centre_log_sigma=(-1.0, 0.0, 0.0, 0.5))
    # s = 16, L + L0 = 1, V = 0.75, m + M0 = 0.27, r + R0 = 0.51: logit =
    # -2 + 0.5 ln 16 + 0 + 0.25 + 2 ln 0.27 - ln 0.51 = -2.309028, sigmoid = 0.090378
    assert float(model.loss_hazard(16.0, 0.99, 0.75, 0.25, 0.5)) == pytest.approx(
        0.090378, abs=1e-6)
    assert float(model.centre_sigma(16.0, 0.99, 2.0)) == pytest.approx(1.0, abs=1e-12)
    # centre (12, 12) -> (15, 16): 5 px over a side of 10 px
    assert image_motion(np.array([7.0, 7.0, 10.0, 10.0]), np.array([10.0, 11.0, 10.0, 10.0])) \
        == pytest.approx(0.5)
    assert image_motion(np.array([0.0, 0.0, 4.0, 4.0]), np.array([90.0, 0.0, 4.0, 4.0])) == 1.0
    assert image_motion(None, np.array([13.0, 14.0, 4.0, 4.0])) == 0.0  # not seen before
    # centre (110, 100) in 160 x 120: 50 px from (80, 60), half-diagonal 100 px
    assert centre_offset(np.array([105.0, 95.0, 10.0, 10.0]), 160, 120) == pytest.approx(0.5)


def test_the_tracker_loses_a_target_that_moves_or_sits_off_centre_as_its_hazard_says():
    # hazard sigmoid(60 + 80 ln(m + 0.02)) or sigmoid(60 + 80 ln(r + 0.01)): logit -253
    # or -308 at rest and centred, +22 at m = 0.6, -34 at r = 0.3, +20 at r = 0.6
    still_or_moving = TrackerErrorModel(loss_logit=(60.0, 0.0, 0.0, 0.0, 80.0, 0.0),
                                        recover_prob=0.0)
    off_centre = TrackerErrorModel(loss_logit=(60.0, 0.0, 0.0, 0.0, 0.0, 80.0),
                                   recover_prob=0.0)
    centred = np.array([75.0, 55.0, 10.0, 10.0])
    for model in (still_or_moving, off_centre):  # a still, centred target is kept
        tracker = ModelTracker(model, seed=1, image_size=IMAGE)
        tracker.init(centred)
        for _ in range(200):
            tracker.update(centred, 1.0, 5.0, [])
        assert not tracker.lost
    tracker = ModelTracker(still_or_moving, seed=1, image_size=IMAGE)
    tracker.init(centred)
    tracker.update(centred + np.array([6.0, 0.0, 0.0, 0.0]), 1.0, 5.0, [])  # 0.6 sides
    assert tracker.lost
    tracker = ModelTracker(off_centre, seed=1, image_size=IMAGE)
    tracker.init(centred)
    tracker.update(centred + np.array([30.0, 0.0, 0.0, 0.0]), 1.0, 5.0, [])  # r = 0.3: kept
    assert not tracker.lost  # sigmoid(-34): motion 3 sides has no weight in this model
    tracker.update(centred + np.array([60.0, 0.0, 0.0, 0.0]), 1.0, 5.0, [])  # r = 0.6
    assert tracker.lost


def test_fit_counts_only_losses_of_half_a_second_as_onsets():
    # one episode at 30 Hz, IoU 0.8 except three 5-frame dips (< 0.5 s) and one
    # 30-frame loss (1 s): one onset, and the loss recovers once in 30 lost frames
    frames = 600
    iou = np.full(frames, 0.8)
    for start in (50, 150, 250):
        iou[start:start + 5] = 0.0
    iou[400:430] = 0.0
    vis = np.tile([100.0, 80.0, 20.0, 20.0], (frames, 1))
    track = vis + np.random.default_rng(1).normal(0.0, 1.0, (frames, 4))
    sample = ErrorSample(
        episode=np.zeros(frames, int), visible_box=vis, projected_box=vis,
        visibility=np.ones(frames), lux=np.full(frames, 2.0), track_box=track,
        confidence=np.full(frames, 0.9), iou=iou, distractor_iou=np.zeros(frames),
        distractor_visible=np.zeros(frames, bool), motion=np.zeros(frames),
        offset=np.zeros(frames))
    fitted = fit_error_model(sample, frame_period_s=1.0 / 30.0)
    assert fitted.recover_prob == pytest.approx(1.0 / 30.0)
    residuals = error_residuals(fitted, sample, frame_period_s=1.0 / 30.0)
    assert residuals["onsets_measured"] == 1.0
    # frame by frame every dip is an onset
    assert error_residuals(fitted, sample, min_loss_s=0.0)["onsets_measured"] == 4.0


def test_model_parameters_round_trip_and_bad_files_name_the_key(tmp_path):
    shipped = TrackerErrorModel.load()  # the committed fit
    assert shipped.frames > 1000
    assert TrackerErrorModel.from_json(shipped.to_json()) == shipped
    data = json.loads(DEFAULT_PARAMETERS.read_text())
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**data, "drift": 1.0}))
    with pytest.raises(ValueError, match=r"bad.json: unknown keys \['drift'\]"):
        TrackerErrorModel.load(path)
    path.write_text(json.dumps({**data, "recover_prob": 1.5}))
    with pytest.raises(ValueError, match=r"bad.json.*recover_prob"):
        TrackerErrorModel.load(path)
    # a file of the earlier form (no motion or offset terms) reads with those terms 0
    path.write_text(json.dumps({**data, "centre_log_sigma": [-1.0, 0.1, 0.2],
                                "loss_logit": [-5.0, 0.3, -0.1, 0.6]}))
    earlier = TrackerErrorModel.load(path)
    assert earlier.centre_log_sigma == (-1.0, 0.1, 0.2, 0.0)
    assert earlier.loss_logit == (-5.0, 0.3, -0.1, 0.6, 0.0, 0.0)


def test_model_mode_rejects_images_and_bad_sources():
    with pytest.raises(ValueError, match="makes no camera frame"):
        NightPursuitEnv(straight_car_config(), observation_source="model", include_image=True)
    with pytest.raises(ValueError, match="observation_source must be one of"):
        NightPursuitEnv(straight_car_config(), observation_source="camera")


def test_controllers_share_one_interface_and_the_residual_of_zero_is_the_servo():
    config = replace(straight_car_config(), duration_s=1.0)
    env = NightPursuitEnv(config, observation_source="model")
    try:
        servo = ServoController("ibvs")
        assert isinstance(servo, Controller)
        reference = run_episode(env, servo, seed=1)
        assert reference.steps == env.loop.config.frames
        assert 0.0 <= reference.lock_fraction <= 1.0

        class ZeroPolicy:  # an SB3-like model that never corrects the servo
            def predict(self, observation, deterministic=True):
                assert "servo" in observation
                return np.zeros((1, 4), np.float32), None

        residual = PolicyController(ZeroPolicy(), residual_scale=0.5)
        assert isinstance(residual, Controller)
        assert run_episode(env, residual, seed=1) == reference
        with pytest.raises(ValueError, match="servo='oracle'"):
            ServoController("oracle").reset(env)
    finally:
        env.close()
    wrapped = ServoResidual(NightPursuitEnv(config, observation_source="model"), scale=0.5)
    try:
        obs, _ = wrapped.reset(seed=1)
        assert set(obs) == set(wrapped.observation_space.spaces)
        total = 0.0
        for _ in range(env.loop.config.frames):
            obs, reward, terminated, _, _ = wrapped.step(np.zeros(4, np.float32))
            total += reward
            assert "servo" in obs and not terminated
        assert total == pytest.approx(reference.reward)
    finally:
        wrapped.close()


def test_privileged_loop_rejects_an_unknown_controller():
    with pytest.raises(ValueError, match="controller must be one of"):
        PrivilegedLoop(straight_car_config(), TrackerErrorModel(), controller="pid")


def test_a_loss_onto_a_distractor_follows_it_until_it_hides():
    model = TrackerErrorModel(distractor_prob=1.0, recover_prob=0.0,
                              loss_logit=(60.0, 0.0, 0.0, 0.0, 0.0, 0.0))  # lost at once
    tracker = ModelTracker(model, seed=0, image_size=IMAGE)
    target = np.array([40.0, 30.0, 10.0, 10.0])
    near, far = np.array([55.0, 30.0, 8.0, 8.0]), np.array([140.0, 90.0, 8.0, 8.0])
    tracker.init(target)
    assert np.array_equal(tracker.update(target, 1.0, 5.0, [far, None, near]).box, near)
    moved = near + np.array([3.0, 1.0, 0.0, 0.0])
    assert np.array_equal(tracker.update(target, 1.0, 5.0, [far, None, moved]).box, moved)
    hidden = tracker.update(target, 1.0, 5.0, [far, None, None]).box  # then drifts from there
    assert tracker.lost and np.array_equal(hidden[2:], moved[2:])


def test_a_frame_without_a_track_keeps_the_observation_space():
    env = NightPursuitEnv(replace(straight_car_config(), duration_s=1.0), resolution=SMALL)
    try:
        env.reset(seed=0)
        env.loop.stop_tracking()  # from now on the loop has no track (as on a failed frame)
        obs, *_ = env.step(env.servo_action())
        assert env.last_step.track is None
        assert obs in env.observation_space
        assert not obs["box"].any() and obs["confidence"][0] == 0.0 and obs["status"] == 2
    finally:
        env.close()
