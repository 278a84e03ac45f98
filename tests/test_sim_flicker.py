"""Street-lamp flicker (sim.world.LampConfig.flicker, LampFlicker, World.lights)."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from sim.targets import RoadMotion, TargetSpec
from sim.world import LampConfig, LampFlicker, LayoutConfig, World, WorldConfig

SMALL = LayoutConfig(blocks=(2, 2), trees=0, bridge=False)
CONFIG = WorldConfig(target=TargetSpec("car", RoadMotion(), name="target car"), layout=SMALL)


def world_with(**lamp: object) -> World:
    return World(replace(CONFIG, layout=replace(SMALL, lamps=LampConfig(**lamp))), seed=5)


def lamp_intensities(world: World, exposure_s: float = 0.0) -> np.ndarray:
    return np.array([lt.intensity_cd for lt in world.lights(exposure_s)
                     if lt.name.startswith("lamp ")])


# ----------------------------------------------------------------------------- mains ripple


@pytest.mark.parametrize("mains_hz", [50, 60])
@pytest.mark.parametrize("depth", [0.0, 0.4, 1.0])
def test_mains_mean_over_whole_ripple_periods_is_the_mean_intensity(mains_hz, depth):
    period = 1.0 / (2 * mains_hz)
    for phase in (0.0, 1.1, 4.0):
        f = LampFlicker(LampConfig(flicker="mains", mains_hz=mains_hz, modulation_depth=depth),
                        phase, np.random.default_rng(0))
        for start, periods in ((0.0, 1), (0.0123, 3), (7.77, 50)):
            assert f.factor(start, start + periods * period) == pytest.approx(1.0, abs=1e-9)


def test_mains_partial_windows_match_the_integral():
    depth, hz = 0.6, 50
    omega = 2 * math.pi * 2 * hz
    f = LampFlicker(LampConfig(flicker="mains", mains_hz=hz, modulation_depth=depth), 0.0,
                    np.random.default_rng(0))
    # Instant at the crest; mean over the first quarter ripple period: 1 + 2 m / pi.
    assert f.factor(0.0, 0.0) == pytest.approx(1.0 + depth)
    assert f.factor(0.0, math.pi / (2 * omega)) == pytest.approx(1.0 + 2 * depth / math.pi)
    # Any window against a fine trapezoid of the instantaneous values.
    a, b = 0.0031, 0.0031 + 1 / 30
    t = np.linspace(a, b, 200_001)
    inst = 1.0 + depth * np.cos(omega * t)
    trapezoid = float(np.sum((inst[1:] + inst[:-1]) / 2 * np.diff(t))) / (b - a)
    assert f.factor(a, b) == pytest.approx(trapezoid, abs=1e-9)


def test_a_30hz_camera_sees_the_attenuated_alias_of_100hz_ripple():
    depth, exposure = 0.5, 1 / 30
    omega = 2 * math.pi * 100
    x = omega * exposure / 2
    bound = depth * abs(math.sin(x)) / x  # amplitude of the exposure-averaged ripple
    f = LampFlicker(LampConfig(flicker="mains", modulation_depth=depth), 0.7,
                    np.random.default_rng(0))
    dev = np.array([f.factor(k / 30 - exposure, k / 30) - 1.0 for k in range(1, 31)])
    assert np.max(np.abs(dev)) <= bound + 1e-12
    # 100 Hz / 30 Hz = 3 1/3: the frame phases repeat every 3 frames, 120 degrees apart.
    assert np.max(np.abs(dev)) >= 0.5 * bound
    assert dev[:27] == pytest.approx(dev[3:])


# ----------------------------------------------------------------------------- failing lamps


@pytest.mark.parametrize(("mean_on", "mean_off", "dim"), [(1.5, 0.5, 0.0), (0.3, 0.9, 0.2)])
def test_failing_long_run_on_fraction(mean_on, mean_off, dim):
    horizon = 20_000.0
    p_on = mean_on / (mean_on + mean_off)
    # Time average of a two-state Markov chain with switching rate sum lam:
    # standard deviation sqrt(2 p q / (lam T)); allow 5 of them.
    lam = 1 / mean_on + 1 / mean_off
    tol = 5 * math.sqrt(2 * p_on * (1 - p_on) / (lam * horizon)) * (1 - dim)
    cfg = LampConfig(flicker="failing", mean_on_s=mean_on, mean_off_s=mean_off, dim_level=dim,
                     modulation_depth=0.0)
    for seed in range(3):
        f = LampFlicker(cfg, 0.0, np.random.default_rng(seed))
        assert f.factor(0.0, horizon) == pytest.approx(p_on + (1 - p_on) * dim, abs=tol)


def test_failing_levels_are_lit_or_dim_with_ripple_while_lit():
    cfg = LampConfig(flicker="failing", dim_level=0.25, modulation_depth=0.3, mean_on_s=0.5,
                     mean_off_s=0.5)
    f = LampFlicker(cfg, 0.0, np.random.default_rng(3))
    omega = 2 * math.pi * 100
    t = np.arange(0.0, 60.0, 0.0137)
    level = np.array([f.factor(s, s) for s in t]) / (1 + 0.3 * np.cos(omega * t))
    assert np.all(np.isclose(level, 1.0) | np.isclose(level, 0.25))
    assert 0.3 < np.isclose(level, 1.0).mean() < 0.7


def test_failing_process_does_not_depend_on_the_query_times():
    cfg = LampConfig(flicker="failing", mean_on_s=0.2, mean_off_s=0.1, dim_level=0.1)
    dense = LampFlicker(cfg, 0.4, np.random.default_rng(9))
    sparse = LampFlicker(cfg, 0.4, np.random.default_rng(9))
    for t in np.arange(0.0, 50.0, 1 / 240):  # a fast renderer queries often
        dense.factor(max(0.0, t - 1 / 60), t)
    for t in (3.3, 17.0, 49.9):
        assert sparse.factor(t - 1 / 30, t) == dense.factor(t - 1 / 30, t)
        assert sparse.factor(t, t) == dense.factor(t, t)


# ----------------------------------------------------------------------------- in the world


def test_flicker_none_leaves_the_lights_and_episodes_unchanged():
    steady = World(replace(CONFIG), seed=5)
    quiet = world_with(flicker="none", modulation_depth=1.0, flicker_fraction=0.5,
                       dim_level=0.5)
    failing = world_with(flicker="failing")
    with steady, quiet, failing:
        for _ in range(30):
            for w in (steady, quiet, failing):
                w.step()
        assert quiet.lights() == steady.lights() == steady.lights(1 / 30)
        lamps = [lt for lt in steady.lights() if lt.name.startswith("lamp ")]
        assert lamps == [LampConfig().light_at(lamp.head, lamp.name)
                         for lamp in steady.layout.lamps]
        # Flicker draws its own seeds: the targets and the drone move as without it.
        for a, b in zip(steady.targets, failing.targets, strict=True):
            assert np.array_equal(a.position, b.position)
        assert np.array_equal(steady.drone.state().position, failing.drone.state().position)


def test_flicker_is_deterministic_per_seed():
    def run(world: World, seed: int) -> np.ndarray:
        world.reset(seed)
        rows = []
        for _ in range(40):
            world.step()
            rows.append(lamp_intensities(world, 1 / 60))
        return np.array(rows)

    cfg = dict(flicker="failing", mean_on_s=0.05, mean_off_s=0.05, dim_level=0.1)
    with world_with(**cfg) as a, world_with(**cfg) as b:
        first = run(a, 3)
        assert np.array_equal(first, run(b, 3))
        assert np.array_equal(first, run(a, 3))
        assert not np.array_equal(first, run(b, 4))
        assert np.unique(first).size > 2


def test_which_lamps_flicker():
    with world_with(flicker="mains", modulation_depth=1.0, flicker_fraction=0.25) as w:
        n = len(w.layout.lamps)
        moved = lamp_intensities(w) != LampConfig().intensity_cd
        assert moved.sum() == round(0.25 * n)
        # Whole ripple periods average back to the mean intensity, at any time.
        assert lamp_intensities(w, 3 / 100) == pytest.approx(LampConfig().intensity_cd)
    with world_with(flicker="mains", modulation_depth=1.0, flicker_lamps=(4, 0)) as w:
        assert np.flatnonzero(lamp_intensities(w) != LampConfig().intensity_cd).tolist() == [0, 4]


@pytest.mark.parametrize(("field", "value"), [
    ("flicker", "strobe"), ("mains_hz", 55), ("modulation_depth", 1.5),
    ("modulation_depth", -0.1), ("mean_on_s", 0.0), ("mean_off_s", -1.0),
    ("dim_level", 1.0), ("flicker_fraction", 1.2), ("flicker_lamps[1]", (1, -2)),
    ("flicker_lamps", (3, 3)),
])
def test_invalid_flicker_parameters_name_field_and_value(field, value):
    name = field.split("[")[0]
    shown = repr(value[1] if "[" in field else value)
    with pytest.raises(ValueError, match=rf"LampConfig\.{re.escape(field)} .*{re.escape(shown)}"):
        LampConfig(**{name: value})


@pytest.mark.parametrize(("field", "value"), [("mains_hz", True), ("flicker_lamps", 7)])
def test_flicker_parameters_of_the_wrong_type_are_type_errors(field, value):
    with pytest.raises(TypeError, match=rf"LampConfig\.{field} .*{re.escape(repr(value))}"):
        LampConfig(**{field: value})


def test_invalid_lamp_selection_and_exposure():
    with pytest.raises(ValueError, match=r"LampConfig\.flicker_fraction must be 1 when "
                                         r"flicker_lamps is given, got 0\.5"):
        LampConfig(flicker_lamps=(1,), flicker_fraction=0.5)
    with pytest.raises(ValueError, match=r"LampConfig\.flicker_lamps must index the \d+ lamps"):
        world_with(flicker="mains", flicker_lamps=(0, 999))
    with World(CONFIG) as w, pytest.raises(ValueError, match=r"World\.lights\.exposure_s.*-0\.1"):
        w.lights(-0.1)
    f = LampFlicker(LampConfig(flicker="failing"), 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"start_s=2\.0, end_s=1\.0"):
        f.factor(2.0, 1.0)
