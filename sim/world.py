"""The night-flight world: one PyBullet DIRECT client and what it holds.

Ground, roads, buildings, trees, a bridge, street lamps, the chasing quadrotor and the targets.
The scenery's parts live in their own modules (all re-exported here): :mod:`sim.layout`
(layout config and generation), :mod:`sim.lamps` (street lamps and their flicker),
:mod:`sim.emissive` (lit windows, signs, LED strips), :mod:`sim.scenery` (meshes and
collision of the scenery).

Frames and units: world x east, y north, z up (PyBullet axes), metres, seconds;
yaw angles of placed objects counter-clockwise from east. The drone's own
conventions (NED setpoints, FRD rates) are in :mod:`sim.quadrotor` and
:mod:`sim.control`.

Static scenery is fixed by :class:`LayoutConfig` (including its own
``layout_seed``) and built once; :meth:`World.reset` only re-seeds and re-places
the moving parts (drone, targets, wind), so it never rebuilds the client.
Scenery is merged into a few visual-only mesh bodies (one per texture) plus one
compound static collision body, which keeps rendering cheap; per-object names and
bounds are kept as :class:`sim.assets.Obstacle` boxes (:meth:`World.static_aabbs`).

Albedo: every body is white (``rgbaColor`` 1) with a texture holding linear albedo
as ``255 * rho`` (see :mod:`sim.assets`), so a render with ambient 1 and no
diffuse or specular light returns albedo. Light sources are not in the render;
:meth:`World.lights` lists them for the night camera model. Surfaces that glow (lit
windows, shop signs, LED strips; :class:`EmissiveConfig`) carry emission maps next to
their textures (:attr:`sim.assets.AssetRegistry.emission`), which the OpenGL renderer
draws as luminance in cd/m^2.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pybullet as p

from adtrack.errors import InvalidValue
from adtrack.fields import check_argument, check_fields, required, spec, spec_factory
from sim import assets
from sim.assets import Mesh, Obstacle
from sim.control import GRAVITY, ControllerGains
from sim.emissive import (
    EMISSIVE_KEY,
    SIGN_COLOURS,
    STRIP_COLOURS,
    WINDOW_COLOURS,
    EmissiveConfig,
    sign_meshes,
)
from sim.groundtruth import LIGHT_COLUMNS, unshadowed_illuminance
from sim.lamps import FLICKER_MODES, FLICKER_PRE_ROLL_S, MAINS_HZ, LampConfig, LampFlicker
from sim.layout import (
    FACADE_WALLS,
    LAYOUT_KINDS,
    PAVEMENT_M,
    Box,
    Layout,
    LayoutConfig,
    StreetLamp,
    Tree,
    build_layout,
)
from sim.lights import WHITE, AmbientLight, DirectionalLight, PointLight, SpotLight, light_row
from sim.quadrotor import Quadrotor, QuadrotorParams, rotation_from_quaternion
from sim.render import load_egl
from sim.scenery import (
    BARK,
    CONCRETE,
    FACADE_TILE_M,
    FOLIAGE,
    JUNCTION_Z,
    LAMP_LENS,
    PAVEMENT_ALBEDO,
    PAVEMENT_Z,
    POLE,
    ROAD_Z,
    facade_mesh,
    props_mesh,
    road_meshes,
    static_collision,
)
from sim.targets import (
    GROUND_KINDS,
    HALF_EXTENTS,
    Target,
    TargetSpec,
    WaypointMotion,
    build_mover,
)
from sim.wind import WindConfig, WindModel

#: The world's own names and those it re-exports from the modules it was split into
#: (:mod:`sim.lamps`, :mod:`sim.emissive`, :mod:`sim.layout`, :mod:`sim.scenery`), which
#: stay importable from here.
__all__ = [
    "BARK", "CONCRETE", "EMISSIVE_KEY", "FACADE_TILE_M", "FACADE_WALLS", "FLICKER_MODES",
    "FLICKER_PRE_ROLL_S", "FOLIAGE", "JUNCTION_Z", "LAMP_LENS", "LAYOUT_KINDS", "MAINS_HZ",
    "PAVEMENT_ALBEDO", "PAVEMENT_M", "PAVEMENT_Z", "POLE", "ROAD_Z", "SIGN_COLOURS",
    "STRIP_COLOURS", "WINDOW_COLOURS", "Box", "DroneStart", "EmissiveConfig", "LampConfig",
    "LampFlicker", "Layout", "LayoutConfig", "StreetLamp", "Tree", "World", "WorldConfig",
    "build_layout",
]


@dataclass(frozen=True)
class DroneStart:
    """Where the chasing drone starts (world frame, metres, radians)."""

    distance_m: float = spec(15.0, "Horizontal distance behind the first target (opposite its "
                             "heading).", unit="m", low=0.0)
    height_m: float = spec(12.0, "Height above the target's reference point.", unit="m",
                           low=0.0, low_open=True)
    position: tuple[float, float, float] | None = spec(
        None, "Absolute start (east, north, up) instead; then yaw_ned is used.", unit="m")
    yaw_ned: float = spec(0.0, "Heading for an absolute start, clockwise from north.",
                          unit="rad")

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines a world (see :mod:`sim.presets` for ready-made ones)."""

    target: TargetSpec = required("THE target (index 0 of World.targets).")
    distractors: tuple[TargetSpec, ...] = spec(
        (), "Other moving objects (indices 1.. of World.targets).")
    layout: LayoutConfig = spec_factory(LayoutConfig, "Static scenery.")
    ambient: AmbientLight = spec_factory(lambda: AmbientLight(0.05, WHITE),
                                         "Sky / moon ambient light.")
    sun: DirectionalLight | None = spec(
        None, "Sun or moon as a directional light (None at night without a moon).")
    physics_hz: int = spec(240, "Physics rate.", unit="Hz", low=100, high=2000)
    quadrotor: QuadrotorParams = spec_factory(QuadrotorParams, "Chasing drone parameters.")
    controller: ControllerGains = spec_factory(ControllerGains, "Its velocity controller.")
    wind: WindConfig = spec_factory(WindConfig, "Wind acting on the drone.")
    drone_start: DroneStart = spec_factory(DroneStart, "Where the drone starts on reset.")
    drone_spotlight: SpotLight | None = spec(
        None, "A light carried by the drone, position and direction in its body frame "
              "(x forward, y left, z up); None for no spotlight.")

    def __post_init__(self) -> None:
        check_fields(self)


# ----------------------------------------------------------------------------- the world


def _seed_sequence(seed: object) -> np.random.SeedSequence:
    return np.random.SeedSequence(check_argument(seed, "World.seed", int, low=0))


#: How many times :meth:`World.reset` draws the targets for a drone start in free space.
DRONE_START_DRAWS = 20


class DroneStartBlocked(InvalidValue):
    """The drone's start position is inside an obstacle."""


class World:
    """The night world: one PyBullet DIRECT client, reset without rebuilding it.

    Parameters
    ----------
    config : WorldConfig
        What the world contains.
    seed : int
        Seed of the first episode (targets' routes and starts, wind gusts); >= 0.
    egl : bool
        Load PyBullet's EGL renderer plugin into the client before any body is made
        (EGL only draws bodies created after it loads); see :attr:`egl_plugin`.

    Attributes
    ----------
    client : int
        The PyBullet client id (DIRECT).
    physics_hz : int
        Physics steps per second; ``dt = 1 / physics_hz``.
    time_s : float
        Time since the last reset, seconds.
    drone : sim.quadrotor.Quadrotor
        The chasing drone.
    targets : list of sim.targets.Target
        ``targets[0]`` is THE target, the rest are distractors.
    layout : Layout
        The static scenery as data.
    ambient : sim.lights.AmbientLight
        Ambient sky light.
    sun : sim.lights.DirectionalLight or None
        Directional light, if any.
    egl_plugin : int or None
        Id of the loaded EGL plugin, None when not asked for or when it failed to load
        (then only TinyRenderer is available).
    assets : sim.assets.AssetRegistry
        Meshes and texture images of the bodies' visual shapes (for the OpenGL
        renderer, :mod:`sim.glrender`).
    static_body_ids : tuple of int
        Visual bodies of the scenery (ground, roads, buildings, props): the ids that
        static pixels carry in a segmentation render. Collision-only bodies never
        appear in renders.

    Raises
    ------
    ValueError
        For a target or the drone spawned inside an obstacle (naming both and the
        position), an invalid seed, or a motion the layout cannot host.
    """

    def __init__(self, config: WorldConfig, seed: int = 0, egl: bool = False) -> None:
        check_argument(config, "World.config", WorldConfig)
        self._episodes = _seed_sequence(seed)
        self.config = config
        self.physics_hz = config.physics_hz
        self.dt = 1.0 / config.physics_hz
        self.ambient = config.ambient
        self.sun = config.sun
        self.layout = build_layout(config.layout)
        self._obstacles = assets.ObstacleSet(self.layout.obstacles())
        self.client = p.connect(p.DIRECT)
        try:
            self.egl_plugin = load_egl(self.client) if egl else None
            self._build()
            self.reset(seed)
        except BaseException:
            p.disconnect(self.client)
            raise

    # -- construction

    def _build(self) -> None:
        cid = self.client
        p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=cid)
        p.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSubSteps=0,
                                    deterministicOverlappingPairs=1, physicsClientId=cid)
        cfg, layout = self.config, self.layout
        self._check_motions()
        rng = np.random.default_rng(cfg.layout.layout_seed)
        half = layout.half_extent_m
        ground = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        p.createMultiBody(0.0, ground, assets.hidden_visual(cid), physicsClientId=cid)
        static_collision(cid, layout)
        road, pavement = road_meshes(layout)
        bodies: list[int] = []
        with tempfile.TemporaryDirectory(prefix="adtrack-sim-") as tmp:
            build = assets.AssetBuilder(cid, Path(tmp))
            glow = cfg.layout.emissive
            detail = np.random.default_rng([cfg.layout.layout_seed, EMISSIVE_KEY])
            props = props_mesh(layout, build.palette, pavement)
            if glow is not None and cfg.layout.kind == "urban":
                props = Mesh.concat([props, *sign_meshes(layout, build.palette, glow, detail)])
            self.drone = Quadrotor(cid, cfg.quadrotor, cfg.controller, self.dt, build)
            self.targets = [
                Target(cid, spec, build_mover(spec.motion, layout.graph,
                                              self._obstacles.obstacles, JUNCTION_Z), build)
                for spec in (cfg.target, *cfg.distractors)
            ]
            grass = assets.grid_mesh(-half, -half, half, half, 0.0, 10.0, (6.0, 6.0))
            grass_texture = build.texture("grass", assets.grass_texture(rng))
            bodies.append(build.static_body(grass, grass_texture, "grass"))
            road_texture = build.texture("road", assets.road_texture(rng))
            bodies.append(build.static_body(road, road_texture, "road"))
            for style, wall in enumerate(FACADE_WALLS):
                boxes = [b for b in layout.buildings if b.style == style]
                if not boxes:
                    continue
                mesh = Mesh.concat([facade_mesh(b, detail) for b in boxes])
                textures = assets.facade_textures(
                    rng, wall, glow.window_lit_fraction if glow else 0.0,
                    glow.window_luminance_cd_m2 if glow else 0.0, WINDOW_COLOURS)
                emits = glow is not None and bool(textures.emission.any())
                facade = build.texture(f"facade{style}", textures.albedo,
                                       textures.emission if emits else None)
                bodies.append(build.static_body(mesh, facade, f"buildings{style}"))
            palette = build.palette_texture()
            bodies.append(build.static_body(props, palette, "props"))
            for body in (self.drone.body_id, *[t.body_id for t in self.targets]):
                build.apply_texture(body, palette)
        self.static_body_ids = tuple(bodies)
        self.assets = build.registry
        self.wind = WindModel(cfg.wind, self.dt, np.random.default_rng(0))
        lamps = cfg.layout.lamps
        self._lamp_lights = tuple(
            lamps.light_at(lamp.head, lamp.name) for lamp in layout.lamps
        ) if lamps is not None and lamps.on else ()
        flickering = lamps.flickering(len(layout.lamps), cfg.layout.layout_seed) \
            if lamps is not None else ()
        self._flickering = flickering if self._lamp_lights else ()
        self._flicker: tuple[LampFlicker, ...] = ()
        # light_rows' array: the lamps' rows (steady intensities) written once here
        count = len(self._lamp_lights) + sum(t.light_count for t in self.targets) \
            + (cfg.drone_spotlight is not None)
        self._light_rows = np.zeros((count, len(LIGHT_COLUMNS)))
        for i, lamp in enumerate(self._lamp_lights):
            self._light_rows[i] = light_row(lamp)

    def _check_motions(self) -> None:
        """Reject waypoint paths that start in or pass through an obstacle.

        The target's box (its horizontal half-diagonal all round, since the heading
        varies) is checked every metre along the path. Other motions are checked
        where they spawn, on every reset.
        """
        for target in (self.config.target, *self.config.distractors):
            motion = target.motion
            if not isinstance(motion, WaypointMotion):
                continue
            half = np.asarray(HALF_EXTENTS[target.kind])
            radius = np.array([math.hypot(half[0], half[1])] * 2 + [half[2]])
            lift = np.array([0.0, 0.0, half[2] if target.kind in GROUND_KINDS else 0.0])
            pts = np.asarray(motion.waypoints)
            self._check_free(target, pts[0] + lift, half, "spawned inside")
            if motion.loop:
                pts = np.vstack([pts, pts[:1]])
            for a, b in itertools.pairwise(pts):
                n = max(2, math.ceil(np.linalg.norm(b - a)) + 1)
                for point in np.linspace(a, b, n):
                    self._check_free(target, point + lift, radius, "has a waypoint path through")

    def _check_free(self, spec: TargetSpec, centre: np.ndarray, half: np.ndarray,
                    verb: str) -> None:
        obstacle = self._obstacles.first_overlap(centre - half, centre + half)
        if obstacle is not None:
            raise InvalidValue(
                f"target {spec.name!r} ({spec.kind}) {verb} {obstacle.name} at position "
                f"{_fmt(centre)} m; {obstacle.name} spans {_fmt(obstacle.lower)} to "
                f"{_fmt(obstacle.upper)} m"
            )

    # -- episode

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode without rebuilding the client.

        Parameters
        ----------
        seed : int or None
            New episode seed; None continues the sequence of episodes from the last
            seed (so a fixed first seed gives a fixed sequence of episodes).

        A drone start that follows the first target (no fixed ``drone_start.position``)
        and falls inside an obstacle (a bridge deck above a pedestrian, say) draws the
        targets again from their generators, up to :data:`DRONE_START_DRAWS` times: the
        episode stays a function of the seed, and a seed whose first draw was free is
        unchanged.

        Raises
        ------
        ValueError
            When a target would start inside an obstacle, or the drone would after every
            draw.
        """
        if seed is not None:
            self._episodes = _seed_sequence(seed)
        episode = self._episodes.spawn(1)[0]
        wind_seq, *target_seqs = episode.spawn(1 + len(self.targets))
        self.time_s = 0.0
        self.wind.reset(np.random.default_rng(wind_seq))
        self._reset_flicker(episode.spawn(1)[0])
        rngs = [np.random.default_rng(seq) for seq in target_seqs]
        draws = 1 if self.config.drone_start.position is not None else DRONE_START_DRAWS
        for draw in range(draws):
            self._place_targets(rngs)
            try:
                self._place_drone()
                return
            except DroneStartBlocked as exc:
                if draws == 1:
                    raise
                if draw == draws - 1:
                    raise DroneStartBlocked(f"{exc} (after {draws} draws of the targets)") \
                        from exc

    def _place_targets(self, rngs: list[np.random.Generator]) -> None:
        """Spawn every target from its generator, apart from each other and obstacles."""
        placed: list[tuple[np.ndarray, np.ndarray]] = []
        for target, rng in zip(self.targets, rngs, strict=True):
            for _ in range(20):
                target.reset(rng)
                lo, hi = target.aabb()
                if not any(np.all(lo < h + 2.0) and np.all(hi > low - 2.0) for low, h in placed):
                    break
            self._check_spawn(target)
            placed.append(target.aabb())

    def _reset_flicker(self, seq: np.random.SeedSequence) -> None:
        """New flicker processes for the episode (a child of the episode seed).

        The mains phase is drawn once per episode; lamp ``i`` is on supply phase
        ``i mod 3`` (0, 120, 240 degrees), so its light ripple (twice the supply
        frequency) is shifted by twice that.
        """
        if not self._flickering:
            return
        lamps = self.config.layout.lamps
        assert lamps is not None
        mains_phase = float(np.random.default_rng(seq).uniform(0.0, 2.0 * math.pi))
        self._flicker = tuple(
            LampFlicker(lamps, mains_phase + 4.0 * math.pi * (i % 3) / 3.0,
                        np.random.default_rng(child), -FLICKER_PRE_ROLL_S)
            for i, child in zip(self._flickering, seq.spawn(len(self._flickering)), strict=True)
        )

    def _check_spawn(self, target: Target) -> None:
        obstacle = self._obstacles.first_overlap(*target.aabb())
        if obstacle is not None:
            raise InvalidValue(
                f"target {target.name!r} ({target.kind}) spawned inside {obstacle.name} at "
                f"position {_fmt(target.position)} m; {obstacle.name} spans "
                f"{_fmt(obstacle.lower)} to {_fmt(obstacle.upper)} m"
            )

    def _place_drone(self) -> None:
        start = self.config.drone_start
        if start.position is not None:
            position = np.asarray(start.position)
            yaw_ned = start.yaw_ned
        else:
            target = self.targets[0]
            heading = np.array([math.cos(target.yaw), math.sin(target.yaw), 0.0])
            ref = target.state.position
            position = ref - start.distance_m * heading + np.array([0.0, 0.0, start.height_m])
            yaw_ned = math.pi / 2 - target.yaw
        half = np.asarray(self.config.quadrotor.half_extents_m)
        obstacle = self._obstacles.first_overlap(position - half, position + half)
        if obstacle is not None:
            raise DroneStartBlocked(
                f"drone start at position {_fmt(position)} m is inside {obstacle.name} (spans "
                f"{_fmt(obstacle.lower)} to {_fmt(obstacle.upper)} m); change "
                f"WorldConfig.drone_start"
            )
        if position[2] - half[2] <= 0.0:
            raise InvalidValue(f"drone start at height {position[2]:.2f} m is below ground; "
                             f"change WorldConfig.drone_start")
        self.drone.reset(position, yaw_ned)

    def step(self) -> None:
        """Advance one physics step: targets, wind, rotors and controller, then PyBullet."""
        chaser, _ = p.getBasePositionAndOrientation(self.drone.body_id, physicsClientId=self.client)
        chaser = np.asarray(chaser)
        for target in self.targets:
            target.step(self.dt, chaser)
        self.drone.apply_forces(self.wind.step())
        p.stepSimulation(physicsClientId=self.client)
        self.time_s += self.dt

    # -- queries

    def lights(self, exposure_s: float = 0.0) -> list[PointLight | SpotLight]:
        """All local light sources now: street lamps, target lights, the drone spotlight.

        Parameters
        ----------
        exposure_s : float
            Length of the camera exposure ending now, seconds, in
            ``[0, FLICKER_PRE_ROLL_S]``. Flickering lamps (:attr:`LampConfig.flicker`)
            get their mean intensity over ``[time_s - exposure_s, time_s]`` (what a
            sensor integrating over the exposure sees; computed analytically); 0
            samples them at ``time_s``. Steady lights do not depend on it.

        Returns
        -------
        list of PointLight or SpotLight
            Street lamps in :attr:`Layout.lamps` order (when lit), then every
            target's lights, then the drone spotlight (world frame).
        """
        check_argument(exposure_s, "World.lights.exposure_s", unit="s", low=0.0,
                       high=FLICKER_PRE_ROLL_S)
        out: list[PointLight | SpotLight] = list(self._lamp_lights)
        for i, flicker in zip(self._flickering, self._flicker, strict=True):
            lamp = out[i]
            out[i] = replace(lamp, intensity_cd=lamp.intensity_cd * flicker.factor(
                self.time_s - exposure_s, self.time_s))
        for target in self.targets:
            out.extend(target.lights())
        spot = self.config.drone_spotlight
        if spot is not None:
            pos, quat = p.getBasePositionAndOrientation(self.drone.body_id,
                                                        physicsClientId=self.client)
            rot = rotation_from_quaternion(quat)
            position = np.asarray(pos) + rot @ np.asarray(spot.position)
            direction = rot @ np.asarray(spot.direction)
            out.append(spot.moved(tuple(position.tolist()), tuple(direction.tolist())))
        return out

    def light_rows(self, exposure_s: float = 0.0) -> np.ndarray:
        """:meth:`lights` as one (k, 9) array of :data:`sim.groundtruth.LIGHT_COLUMNS` rows.

        The rows of :func:`sim.lights.light_row` of :meth:`lights` in its order, the same
        floats, except that a drone target's strobe is always a row (intensity 0 while
        off). One array updated in place and returned by every call (the lamps' steady
        rows are written once; flicker, target lights and the drone spotlight each call).
        """
        check_argument(exposure_s, "World.light_rows.exposure_s", unit="s", low=0.0,
                       high=FLICKER_PRE_ROLL_S)
        rows = self._light_rows
        for i, flicker in zip(self._flickering, self._flicker, strict=True):
            rows[i, 3] = self._lamp_lights[i].intensity_cd * flicker.factor(
                self.time_s - exposure_s, self.time_s)
        start = len(self._lamp_lights)
        for target in self.targets:
            end = start + target.light_count
            target.light_rows(rows[start:end])
            start = end
        spot = self.config.drone_spotlight
        if spot is not None:
            pos, quat = p.getBasePositionAndOrientation(self.drone.body_id,
                                                        physicsClientId=self.client)
            rot = rotation_from_quaternion(quat)
            x, y, z = (np.asarray(pos) + rot @ np.asarray(spot.position)).tolist()
            ax, ay, az = (rot @ np.asarray(spot.direction)).tolist()
            norm = math.sqrt(ax * ax + ay * ay + az * az)  # as SpotLight normalises
            rows[start] = (x, y, z, spot.intensity_cd, ax / norm, ay / norm, az / norm,
                           math.cos(spot.outer_angle_rad), math.cos(spot.inner_angle_rad))
        return rows

    def illuminance_lux(self, point: np.ndarray, exposure_s: float = 0.0) -> float:
        """Unshadowed illuminance at ``point`` (world frame, m), lux, from :meth:`light_rows`.

        The ambient sky, the sun and :func:`sim.groundtruth.unshadowed_illuminance` of
        the local lights, in that order (no shadows, no surface orientation).
        """
        total = float(self.ambient.illuminance_lux)
        if self.sun is not None:
            total += float(self.sun.illuminance_lux)
        return unshadowed_illuminance(np.asarray(point, dtype=np.float64),
                                      self.light_rows(exposure_s), total)

    def body_ids_of_target(self, index: int) -> tuple[int, ...]:
        """PyBullet body ids whose segmentation pixels belong to target ``index``."""
        if not 0 <= index < len(self.targets):
            raise IndexError(f"target index must be in [0, {len(self.targets)}), got {index!r}")
        return (self.targets[index].body_id,)

    def static_aabbs(self) -> list[Obstacle]:
        """Named bounds of every static solid (buildings, bridge, trees, lamp poles)."""
        return list(self._obstacles.obstacles)

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fmt(v: Iterable[float]) -> str:
    x, y, z = v
    return f"({x:.2f}, {y:.2f}, {z:.2f})"
