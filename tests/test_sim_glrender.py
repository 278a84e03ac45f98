"""The OpenGL camera renderer on the real world: agreement with TinyRenderer, fallback."""

from __future__ import annotations

import multiprocessing
import subprocess
import sys

import numpy as np
import pytest

from sim import glrender
from sim.camera import CameraConfig
from sim.presets import world_config
from sim.render import render_view
from sim.session import Session, SessionConfig
from sim.world import World

needs_gl = pytest.mark.skipif(not glrender.available(),
                              reason="no OpenGL context over EGL on this machine")


@pytest.fixture(scope="module")
def world():
    w = World(world_config("urban_night"), seed=2)
    yield w
    w.close()


@needs_gl
def test_textured_world_renders_like_tinyrenderer(world):
    # The world's meshes and textures (palette patches, tiled grass, road, facades)
    # reach OpenGL from World.assets: each body shows the same albedo as PyBullet's
    # own renderer (medians per body; trilinear filtering blurs fine texture detail).
    session = Session(world, SessionConfig(camera=CameraConfig(width=160, height=120)))
    session.reset(2)
    for _ in range(3):
        session.step()
    camera, intr = session.camera, session.camera.intrinsics
    pose = camera.pose_in(world)
    cfg = session.config.camera
    tiny = render_view(world.client, pose, intr, cfg.near_m, cfg.far_m, "tiny")
    gl = glrender.GLRenderer(world.client, intr.width, intr.height, world.assets).render(
        pose, intr, cfg.near_m, cfg.far_m)
    same = gl.segmentation == tiny.segmentation
    assert same.mean() > 0.98
    bodies = [b for b in np.unique(tiny.segmentation) if b >= 0
              and (same & (tiny.segmentation == b)).sum() >= 30]
    assert len(bodies) >= 3
    for body in bodies:
        pixels = same & (tiny.segmentation == body)
        np.testing.assert_allclose(np.median(gl.albedo[:, pixels], axis=1),
                                   np.median(tiny.albedo[:, pixels], axis=1), atol=0.03,
                                   err_msg=f"body {body}")
    np.testing.assert_allclose(gl.depth_m[same], tiny.depth_m[same], rtol=2e-3)


@needs_gl
def test_session_frames_say_they_came_from_opengl(world):
    session = Session(world, SessionConfig(camera=CameraConfig(width=64, height=48)))
    frame = session.reset(0)
    assert frame.metadata["renderer"] == "gl"
    assert session.describe()["camera"]["gl_device"] == glrender.device() != "none"


def test_without_egl_the_camera_falls_back_with_one_line(tmp_path):
    # A libEGL that cannot load: the process logs one line and renders with
    # TinyRenderer instead of failing.
    code = (
        "from sim.camera import CameraConfig\n"
        "from sim.presets import world_config\n"
        "from sim.session import Session, SessionConfig\n"
        "from sim.world import World\n"
        "w = World(world_config('urban_night'), seed=0)\n"
        "s = Session(w, SessionConfig(camera=CameraConfig(width=64, height=48)))\n"
        "print('renderer', s.reset(0).metadata['renderer'])\n"
        "print('renderer', s.step().metadata['renderer'])\n"
    )
    env = {"GLCONTEXT_LINUX_LIBEGL": str(tmp_path / "missing-libEGL.so"), "PATH": "/usr/bin",
           "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("renderer tiny") == 2
    warnings = [line for line in done.stderr.splitlines() if "OpenGL over EGL unavailable" in line]
    assert len(warnings) == 1 and "falls back" in warnings[0]


def test_the_module_names_its_device():
    done = subprocess.run([sys.executable, "-m", "sim.glrender"], capture_output=True,
                          text=True, timeout=60, check=False)
    assert done.returncode == 0
    assert done.stdout.startswith("OpenGL device: ")
    assert done.stdout.strip() != "OpenGL device:"


def _first_frame() -> tuple[np.ndarray, str]:
    world = World(world_config("urban_night"), seed=0)
    try:
        session = Session(world, SessionConfig(camera=CameraConfig(width=64, height=48)))
        frame = session.reset(0)
        return frame.image, str(frame.metadata["renderer"])
    finally:
        world.close()


@needs_gl
def test_a_forked_worker_makes_its_own_context_and_the_same_frame():
    # An OpenGL context does not survive fork (gymnasium's AsyncVectorEnv forks by
    # default on Linux): the child makes its own and renders the same frame.
    image, renderer = _first_frame()
    with multiprocessing.get_context("fork").Pool(1) as pool:
        child_image, child_renderer = pool.apply(_first_frame)
    assert renderer == child_renderer == "gl"
    np.testing.assert_array_equal(child_image, image)
