"""World presets as data: layout, lamps, ambient light, wind and the target.

Names match the camera's sensor presets (``sim.camera`` / ``sim.nightcam``):

============== ======== ================ ================ =================================
name           layout   street lamps     ambient (lux)    target
============== ======== ================ ================ =================================
urban_night    urban    sodium, on       0.05 (skyglow)   red car, random turns; 2 cars and
                                                          2 pedestrians as distractors
dusk           urban    LED, on          5 (civil dusk)   red car; same distractors
moonless_rural rural    none             0.002 (stars)    car with headlights; one car
day            urban    off              10 000 + sun     red car, lights off; distractors
============== ======== ================ ================ =================================

Emissive surfaces (:class:`sim.world.EmissiveConfig`): the urban layouts have 30 % of
their windows lit, shop signs on 35 % and LED strips on 15 % of the building faces
that look onto a road (by day their light is lost in the daylight: a window of 30
cd/m^2 next to a facade of ~1000 cd/m^2); the rural farm buildings have 15 % of
their windows lit and no signs.

Illuminance figures: clear moonless night sky ~0.001-0.002 lux, urban skyglow
~0.05-0.1 lux on the ground away from lamps, end of civil twilight ~3 lux,
overcast day ~1e3-1e4 lux, direct sun up to ~1e5 lux.

:func:`world_config` returns a preset, optionally with another kind of target
(``"car"``, ``"pedestrian"`` or an evasive ``"drone"``).
"""

from __future__ import annotations

from dataclasses import replace

from adtrack.errors import InvalidValue
from sim.lights import AmbientLight, DirectionalLight
from sim.targets import EvasiveFlight, RoadMotion, TargetSpec
from sim.wind import WindConfig
from sim.world import EmissiveConfig, LampConfig, LayoutConfig, WorldConfig

#: Colour weights of light sources (linear RGB, normalised by sim.lights).
SODIUM = (0.58, 0.34, 0.08)
LED_WARM = (0.36, 0.34, 0.30)
NIGHT_SKY = (0.28, 0.32, 0.40)
DAYLIGHT_SKY = (0.30, 0.33, 0.37)
SUNLIGHT = (0.35, 0.34, 0.31)

URBAN = LayoutConfig(kind="urban", blocks=(3, 3), block_m=70.0, trees=30, bridge=True,
                     lamps=LampConfig(colour=SODIUM), layout_seed=0)
RURAL = LayoutConfig(kind="rural", building_height_m=(5.0, 9.0), trees=90, bridge=True,
                     lamps=None, layout_seed=0,
                     emissive=EmissiveConfig(window_lit_fraction=0.15, sign_fraction=0.0,
                                             strip_fraction=0.0))

TARGET_CAR = TargetSpec("car", RoadMotion(cruise_speed_mps=9.0), colour=(0.5, 0.05, 0.04),
                        name="target car")
TARGET_PEDESTRIAN = TargetSpec("pedestrian", RoadMotion(cruise_speed_mps=1.4, lane="pavement"),
                               colour=(0.45, 0.4, 0.1), name="target pedestrian")
TARGET_DRONE = TargetSpec("drone", EvasiveFlight(start=(0.0, 35.0, 15.0)),
                          colour=(0.7, 0.7, 0.72), name="target drone")
TARGETS = {"car": TARGET_CAR, "pedestrian": TARGET_PEDESTRIAN, "drone": TARGET_DRONE}

URBAN_DISTRACTORS = (
    TargetSpec("car", RoadMotion(cruise_speed_mps=8.0), colour=(0.5, 0.06, 0.05),
               name="distractor car 1"),
    TargetSpec("car", RoadMotion(cruise_speed_mps=10.0), colour=(0.08, 0.1, 0.3),
               name="distractor car 2"),
    TargetSpec("pedestrian", RoadMotion(cruise_speed_mps=1.3, lane="pavement"),
               colour=(0.2, 0.25, 0.45), name="distractor pedestrian 1"),
    TargetSpec("pedestrian", RoadMotion(cruise_speed_mps=1.5, lane="pavement"),
               colour=(0.5, 0.45, 0.4), name="distractor pedestrian 2"),
)

WORLD_PRESETS: dict[str, WorldConfig] = {
    "urban_night": WorldConfig(
        target=TARGET_CAR,
        distractors=URBAN_DISTRACTORS,
        layout=URBAN,
        ambient=AmbientLight(0.05, NIGHT_SKY),
        wind=WindConfig(mean_mps=(1.5, 0.5, 0.0), gust_sigma_mps=(0.5, 0.5, 0.2)),
    ),
    "dusk": WorldConfig(
        target=TARGET_CAR,
        distractors=URBAN_DISTRACTORS,
        layout=replace(URBAN, lamps=LampConfig(colour=LED_WARM)),
        ambient=AmbientLight(5.0, NIGHT_SKY),
        wind=WindConfig(mean_mps=(2.0, 0.0, 0.0), gust_sigma_mps=(0.6, 0.6, 0.2)),
    ),
    "moonless_rural": WorldConfig(
        target=replace(TARGET_CAR, colour=(0.3, 0.3, 0.32)),
        distractors=(TargetSpec("car", RoadMotion(cruise_speed_mps=12.0),
                                colour=(0.1, 0.1, 0.12), name="distractor car"),),
        layout=RURAL,
        ambient=AmbientLight(0.002, NIGHT_SKY),
        wind=WindConfig(mean_mps=(3.0, 1.0, 0.0), gust_sigma_mps=(1.0, 1.0, 0.3)),
    ),
    "day": WorldConfig(
        target=replace(TARGET_CAR, lights_on=False),
        distractors=tuple(replace(d, lights_on=False) for d in URBAN_DISTRACTORS),
        layout=replace(URBAN, lamps=LampConfig(colour=LED_WARM, on=False)),
        ambient=AmbientLight(10_000.0, DAYLIGHT_SKY),
        sun=DirectionalLight((-0.4, -0.3, -0.87), 60_000.0, SUNLIGHT, "sun"),
        wind=WindConfig(mean_mps=(2.5, -1.0, 0.0), gust_sigma_mps=(0.8, 0.8, 0.3)),
    ),
}

#: Names of the built-in world presets.
PRESET_NAMES = tuple(WORLD_PRESETS)


def world_config(name: str, target: str | None = None) -> WorldConfig:
    """Return the world preset ``name``, optionally with another kind of target.

    Parameters
    ----------
    name : str
        One of :data:`PRESET_NAMES`.
    target : {"car", "pedestrian", "drone"} or None
        Replace the preset's target by the standard one of that kind (keeping its
        lights setting); None keeps the preset's target.

    Raises
    ------
    ValueError
        For an unknown preset or target kind (the message lists the known ones).
    """
    if name not in WORLD_PRESETS:
        raise InvalidValue(f"unknown world preset {name!r};"
                           f" known presets: {', '.join(PRESET_NAMES)}")
    config = WORLD_PRESETS[name]
    if target is None:
        return config
    if target not in TARGETS:
        raise InvalidValue(f"unknown target kind {target!r}; known kinds: {', '.join(TARGETS)}")
    return replace(config, target=replace(TARGETS[target], lights_on=config.target.lights_on))
