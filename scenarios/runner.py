"""``adtrack run`` and ``adtrack scenarios``: closed-loop runs of a scenario with metrics and video.

A run builds :class:`envs.loop.PursuitLoop` from a scenario, steps it for the
scenario's duration (one step per camera frame: frame -> tracker -> loss status
-> controller -> vehicle setpoint) and writes into its run directory:

``metrics.json``
    See :func:`scenarios.metrics.summarise` (lock fraction, first loss, IoU, DP, AUC, loss-detection
    precision/recall, camera FPS, per-stage milliseconds, success criteria) plus a
    ``run`` block (scenario, tracker, controller, seed, resolution, versions) and, with a
    MAVLink bridge (``--mavlink``, docs/mavlink.md), its ``mavlink`` message summary.
``frames.csv``
    One row per camera frame, columns :data:`scenarios.records.CSV_COLUMNS` (time, ground-truth box,
    track box, confidence, status, IoU, drone pose and velocity, gimbal angles,
    setpoint, stage times). Missing values (no ground truth, no track) are empty.
``video.mp4``
    With ``--video`` (the default): the frames with overlays, see :mod:`scenarios.video`.
``scenario.yaml``
    The scenario as run (after the command-line overrides): ``adtrack run
    <run dir>/scenario.yaml`` repeats it.

Never a partial overwrite: everything is written into a hidden temporary
directory next to the destination and renamed into place when complete. When the
destination exists already (and is not empty) the run goes to the first free
``<dest>-2``, ``<dest>-3``, ...; an interrupted or failed run leaves nothing behind.
The temporary directory is ``.<dest name>.partial-<pid>-<random>``, ``pid`` being
the process writing it: a run killed outright (``kill -9``, power loss) cannot
remove its own, so every later run into the same parent folder removes those
whose process is gone and names on stderr the ones it keeps (a live process, or
no pid in the name: folders of older versions, to be removed by hand). The pid is
checked on this machine only: do not share a run folder between machines while
runs write into it.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import platform
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import yaml
from tqdm import tqdm

import adtrack
from adtrack.arguments import image_size, integer_at_least
from adtrack.errors import InvalidValue
from adtrack.fields import check_fields, spec, spec_factory
from adtrack.files import current_umask
from adtrack.interface import check_spec
from envs.controller import (
    ControlledLoop,
    PolicyController,
    check_controller_spec,
    controller_label,
    policy_folder,
)
from envs.hud import overlay_of
from scenarios import DEFAULT_SCENARIO
from scenarios.metrics import LOCK_IOU, summarise
from scenarios.records import CSV_COLUMNS, FrameRecord, csv_row, record_of
from scenarios.video import RunVideo

if TYPE_CHECKING:
    from envs.loop import LoopStep, PursuitLoop
    from scenarios.schema import Scenario

#: Default parent of run directories.
RUNS_DIR = Path("runs")
#: Appended to a scenario's source when the command line changed it.
OVERRIDDEN = " (with command-line overrides)"


class RunObserver(Protocol):
    """Something that sees every frame of a run (e.g. a MAVLink bridge, a frame keeper).

    ``on_frame`` is called after each loop step, in frame order, before the next
    step; it may act on the loop for the coming frames (e.g. restart its tracker).
    ``finish`` is called once after the last frame with the run's temporary
    directory (files written there land in the run directory) and returns a block
    for ``metrics.json`` under the observer's ``name``, or None for none.
    """

    name: str

    def on_frame(self, loop: PursuitLoop, step: LoopStep, record: FrameRecord) -> None:
        """See one frame: the loop, its step and the record written for it."""

    def finish(self, run_dir: Path) -> dict[str, Any] | None:
        """End of the run: write into ``run_dir``; return what goes into metrics.json."""


# ----------------------------------------------------------------------------- run directory

#: Name of a staging directory: ``.<dest name>.partial-<pid>-<random>`` (pid: its writer).
_PARTIAL = re.compile(r"^\.(?P<name>.+)\.partial-(?:(?P<pid>\d+)-)?[^-]+$")


def _process_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine (another user's counts)."""
    if pid <= 0:
        return True  # not a pid a writer has: never treat as gone
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, another user's
        return True
    except OverflowError:  # beyond any pid
        return False
    return True


def clean_stale_partials(parent: Path) -> list[Path]:
    """Remove the staging directories in ``parent`` whose writing process is gone.

    Staging directories are ``.<name>.partial-<pid>-<random>`` (see
    :func:`staged_directory`); one left by a killed run (``kill -9``) has a pid that no
    longer runs. Each removed one is reported on stderr, and so is each one kept
    because its process still runs or because its name holds no pid (written by an
    older version: remove it by hand). Returns the removed directories.
    """
    removed: list[Path] = []
    try:
        entries = [p for p in Path(parent).iterdir() if p.name.startswith(".")]
    except OSError:
        return removed
    for path in sorted(entries):
        match = _PARTIAL.match(path.name)
        if match is None or not path.is_dir() or path.is_symlink():
            continue
        pid = match["pid"]
        if pid is None:
            _note(f"stale partial run folder {path} (from an interrupted run of an older "
                  f"version): remove it by hand when no run is writing it")
        elif int(pid) == os.getpid() or _process_alive(int(pid)):
            _note(f"partial run folder {path} is kept: its process {pid} still runs")
        else:
            shutil.rmtree(path, ignore_errors=True)
            if not path.exists():
                removed.append(path)
                _note(f"removed stale partial run folder {path} (its process {pid} is gone)")
    return removed


def _note(text: str) -> None:
    print(f"adtrack: {text}", file=sys.stderr)


def _os_reason(exc: OSError) -> str:
    """An OSError's reason and the user's path it names (never a staging directory's)."""
    reason = exc.strerror or str(exc)
    name = exc.filename
    if name is not None and ".partial-" not in os.fsdecode(name):
        reason += f": {os.fsdecode(name)}"
    return reason


@contextlib.contextmanager
def staged_directory(destination: Path) -> Iterator[tuple[Path, list[Path]]]:
    """Write into a temporary directory; on success rename it to a free destination.

    Yields ``(temporary directory, final)`` where ``final`` is an empty list that
    holds the chosen destination after the block: ``destination`` itself when it
    does not exist (or is an empty directory), else the first free
    ``destination-2``, ``destination-3``, ... . On an exception (or Ctrl-C) the
    temporary directory is removed and nothing else is touched. The rename is
    atomic: a reader sees either no run directory or a complete one.

    The temporary directory is ``.<destination name>.partial-<pid>-<random>``; staging
    directories that killed processes left in the same parent are removed first
    (:func:`clean_stale_partials`).

    Raises
    ------
    ValueError
        When ``destination`` names no directory (``""``, ``"."``, ``".."``, ``"/"``).
    OSError
        When the run directory cannot be created or moved into place; the message
        names ``destination`` and the reason, not the temporary directory.
    """
    destination = Path(destination)
    if destination.name in ("", ".", ".."):
        raise InvalidValue(f"the run directory {str(destination)!r} names no new directory: "
                         f"give a path such as runs/mine")
    try:
        destination.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_partials(destination.parent)
        tmp = Path(tempfile.mkdtemp(prefix=f".{destination.name}.partial-{os.getpid()}-",
                                    dir=destination.parent))
        # mkdtemp makes it private; a run directory is an ordinary one
        tmp.chmod(0o777 & ~current_umask())
    except OSError as exc:
        blocking = next((p for p in destination.parents if p.exists() and not p.is_dir()), None)
        reason = f"{blocking} is a file, not a folder" if blocking else _os_reason(exc)
        raise OSError(f"cannot create the run directory {destination}: {reason}") from None
    final: list[Path] = []
    try:
        yield tmp, final
        for k in range(1, 10_000):
            candidate = destination if k == 1 else destination.with_name(
                f"{destination.name}-{k}")
            try:
                os.rename(tmp, candidate)
            except OSError as exc:
                if candidate.exists() or candidate.is_symlink():
                    continue
                raise OSError(f"cannot move the finished run into {candidate}: "
                              f"{_os_reason(exc)}") from None
            final.append(candidate)
            return
        raise FileExistsError(f"no free run directory next to {destination}")
    finally:
        if not final:
            shutil.rmtree(tmp, ignore_errors=True)


# ----------------------------------------------------------------------------- running


@dataclass(frozen=True)
class RunOptions:
    """Command-line choices of one run (None keeps the scenario's value).

    The fields are checked for their type here; their ranges are the scenario file's
    (:func:`configured_scenario` validates the scenario with them applied). A
    ``controller`` ``policy:PATH`` names an ``examples/train_ppo.py`` output folder; the
    policy flies through :class:`envs.controller.ControlledLoop` on the ibvs servo's
    loop. ``mavlink_options`` without a MAVLink url (``mavlink`` or the scenario's
    ``mavlink.url``) are an error.
    """

    scenario: str = spec(DEFAULT_SCENARIO, "Built-in name or path of a scenario file.")
    tracker: str | None = spec(None, "Tracker spec: a preset, an adapter, module:factory or "
                                     "a plugin name (docs/trackers.md).")
    controller: str = spec("ibvs", "ibvs, oracle or policy:PATH "
                                   "(envs.controller.check_controller_spec).")
    seed: int | None = spec(None, "Episode seed.")
    out: Path | None = spec(None, "Run directory (default runs/<scenario>-<tracker>-"
                                  "<controller>-seed<N>, policy-<folder name> for a policy).")
    video: bool = spec(True, "Write video.mp4.")
    resolution: tuple[int, int] | None = spec(None, "Camera (width, height).", unit="px")
    duration_s: float | None = spec(None, "Simulated time (shorter or longer than the "
                                          "scenario's).", unit="s")
    progress: bool = spec(True, "Show a tqdm progress bar.")
    mavlink: str | None = spec(None, "MAVLink connection string of the bridge (e.g. "
                                     "udpout:127.0.0.1:14550; docs/mavlink.md); overrides "
                                     "the scenario's mavlink.url.")
    realtime: bool = spec(False, "Pace the run to wall time (mavlink.realtime; only with a "
                                 "bridge).")
    mavlink_options: Mapping[str, Any] = spec_factory(dict, "Further BridgeConfig fields over "
                                                            "the scenario's mavlink mapping.")
    controller_options: Mapping[str, Any] = spec_factory(
        dict, "Further ServoConfig fields over the scenario's controller mapping (e.g. "
              "vehicle_max_speed_mps: the autopilot's limits, docs/mavlink.md).")
    tracker_options: Mapping[str, Any] = spec_factory(
        dict, "Tracker settings over the scenario's: TrackerConfig fields for a preset, the "
              "factory's keyword arguments (tracker.options) for any other tracker.")

    def __post_init__(self) -> None:
        if isinstance(self.scenario, os.PathLike):  # a path object is stored as its string
            object.__setattr__(self, "scenario", os.fspath(self.scenario))
        check_fields(self)
        check_controller_spec(self.controller)
        if self.tracker is not None:
            check_spec(self.tracker)


def configured_scenario(options: RunOptions) -> Scenario:
    """The scenario with the command-line overrides applied (and validated again)."""
    from scenarios.schema import load_scenario, scenario_from_mapping

    base = load_scenario(options.scenario)
    data = base.to_dict()
    if options.tracker is not None and options.tracker != data["tracker"]["preset"]:
        # a preset keeps the scenario's TrackerConfig overrides; another tracker takes none
        # of them, and a factory's options belong to the scenario's own tracker only
        data["tracker"] = {**data["tracker"], "preset": options.tracker, "options": {}} \
            if options.tracker in adtrack.PRESETS else {"preset": options.tracker}
    if options.tracker_options:
        tracker = data["tracker"]
        data["tracker"] = {**tracker, **options.tracker_options} \
            if tracker["preset"] in adtrack.PRESETS else \
            {**tracker, "options": {**tracker.get("options", {}), **options.tracker_options}}
    if options.seed is not None:
        data["seed"] = options.seed
    if options.resolution is not None:
        data["camera"]["width"], data["camera"]["height"] = options.resolution
    if options.duration_s is not None:
        data["duration_s"] = options.duration_s
    data["controller"] = {**data["controller"], **options.controller_options}
    source = f"{base.source}{OVERRIDDEN}"
    return scenario_from_mapping(data, name=base.name, source=source)


def bridge_settings(scenario: Scenario, options: RunOptions) -> dict[str, Any] | None:
    """The MAVLink bridge's :class:`envs.mavlink.BridgeConfig` fields, or None for no bridge.

    The scenario's ``mavlink`` mapping, then ``options.mavlink_options``, then
    ``options.mavlink`` (the URL) and ``options.realtime`` on top.
    """
    values = dict(scenario.mavlink)
    values.update(options.mavlink_options)
    if options.mavlink is not None:
        values["url"] = options.mavlink
    if options.realtime:
        values["realtime"] = True
    return values if values.get("url") is not None else None


def scenario_record(scenario: Scenario) -> str:
    """The run directory's ``scenario.yaml``: the scenario as run, minus any signing secret.

    A ``mavlink.signing_passphrase`` is not copied (run directories get shared); the file
    says so, and the run repeats with the passphrase given again
    (``--mavlink-option signing_passphrase=...``) or with a ``signing_key_file``.
    """
    data = scenario.to_dict()
    header = f"# {scenario.name}: as run by adtrack run\n"
    if data["mavlink"].pop("signing_passphrase", None) is not None:
        header += ("# mavlink.signing_passphrase removed: give it again with "
                   "--mavlink-option signing_passphrase=...\n")
    return header + yaml.safe_dump(data, sort_keys=False)


def default_run_dir(scenario: Scenario, controller: str) -> Path:
    """``runs/<scenario>-<tracker>-<controller>-seed<N>``."""
    return RUNS_DIR / (f"{scenario.name}-{scenario.tracker.preset}-{controller_label(controller)}"
                       f"-seed{scenario.seed}")


@dataclass(frozen=True)
class RunResult:
    """Where a run went and what it measured."""

    directory: Path
    metrics: dict[str, Any]


def run(options: RunOptions, observers: Sequence[RunObserver] = ()) -> RunResult:
    """Run a scenario closed-loop and write its run directory (see the module docstring).

    ``observers`` see every frame (:class:`RunObserver`); their ``finish`` blocks go
    into ``metrics.json`` under their names.
    """
    from envs.loop import PursuitLoop

    scenario = configured_scenario(options)
    destination = Path(options.out) if options.out is not None else default_run_dir(
        scenario, options.controller)
    resolution = (scenario.camera.width, scenario.camera.height)
    title = f"{scenario.name}  {scenario.tracker.preset}  " \
            f"{controller_label(options.controller)}  seed {scenario.seed}"
    period = 1.0 / scenario.camera.fps
    settings = bridge_settings(scenario, options)
    if options.realtime and settings is None:
        raise InvalidValue("realtime pacing is for a MAVLink peer: give a MAVLink url "
                         "(--mavlink URL or the scenario's mavlink.url)")
    if options.mavlink_options and settings is None:
        raise InvalidValue(f"--mavlink-option {', '.join(sorted(options.mavlink_options))} "
                         f"is for a MAVLink bridge: give a MAVLink url (--mavlink URL or the "
                         f"scenario's mavlink.url)")
    if destination.name in ("", ".", ".."):
        raise InvalidValue(f"--out {str(destination)!r} names no new run directory: give a "
                         f"path such as runs/mine")
    with contextlib.ExitStack() as stack:
        if settings is not None:
            from envs.mavlink import BridgeConfig, MavlinkBridge

            bridge = MavlinkBridge(BridgeConfig.from_mapping(settings))
            observers = (*observers, stack.enter_context(bridge))
        with staged_directory(destination) as (tmp, final):
            driver = _driver(scenario, options.controller, resolution)
            loop = driver if isinstance(driver, PursuitLoop) else driver.loop
            try:
                records, loop_wall, video_ms = _drive(driver, loop, scenario, tmp, title,
                                                      options, observers)
            finally:
                loop.close()
            metrics = summarise(records, period, scenario.success, loop_wall,
                                {"video": video_ms} if options.video else None)
            metrics["tracker_errors"] = loop.tracker_errors
            metrics["first_tracker_error"] = loop.first_tracker_error
            metrics["confidence_calibration"] = loop.loss.calibration()
            for observer in observers:
                block = observer.finish(tmp)
                if block is not None:
                    metrics[observer.name] = block
            metrics["run"] = {
                "scenario": scenario.name, "description": scenario.description,
                "scenario_file": scenario.source.removesuffix(OVERRIDDEN),
                "tracker": scenario.tracker.preset, "controller": options.controller,
                "seed": scenario.seed, "resolution": list(resolution),
                "camera_hz": scenario.camera.fps, "video": options.video,
                "mavlink": None if settings is None else settings["url"],
                "python": platform.python_version(), "numpy": np.__version__,
            }
            (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n",
                                              encoding="utf-8")
            (tmp / "scenario.yaml").write_text(scenario_record(scenario), encoding="utf-8")
    return RunResult(final[0], metrics)


def _driver(scenario: Scenario, controller: str,
            resolution: tuple[int, int]) -> PursuitLoop | ControlledLoop:
    """The loop with its servo, or (``policy:PATH``) the policy flying the ibvs loop."""
    from envs.loop import PursuitLoop
    from envs.night_pursuit import NightPursuitEnv

    folder = policy_folder(controller)
    if folder is None:
        return PursuitLoop(scenario, tracker=scenario.tracker.preset, controller=controller,
                           resolution=resolution)
    policy = PolicyController.load(folder)
    # only a crash ends the run, as with the servo's loop: no loss lasts longer than the run
    env = NightPursuitEnv(scenario, tracker=scenario.tracker.preset, resolution=resolution,
                          lost_timeout_s=scenario.duration_s, servo="ibvs")
    return ControlledLoop(env, policy)


def _drive(driver: PursuitLoop | ControlledLoop, loop: PursuitLoop, scenario: Scenario,
           tmp: Path, title: str, options: RunOptions,
           observers: Sequence[RunObserver]) -> tuple[list[FrameRecord], float, float]:
    """Step ``driver`` for the scenario's frames; write the CSV (and video) as it goes.

    ``driver`` is ``loop`` itself or a :class:`~envs.controller.ControlledLoop` flying it.
    """
    records: list[FrameRecord] = []
    loop_wall = 0.0
    video_wall = 0.0
    with contextlib.ExitStack() as stack:
        table = stack.enter_context((tmp / "frames.csv").open("w", newline="", encoding="utf-8"))
        writer = csv.writer(table)
        writer.writerow(CSV_COLUMNS)
        video = stack.enter_context(RunVideo(tmp / "video.mp4", scenario.camera.fps, title)) \
            if options.video else None
        bar = stack.enter_context(tqdm(total=scenario.frames, unit="frame", mininterval=0.5,
                                       desc=scenario.name, disable=not options.progress))
        driver.reset(seed=scenario.seed)
        for _ in range(scenario.frames):
            t0 = time.perf_counter()
            step = driver.step()
            loop_wall += time.perf_counter() - t0
            record = record_of(step)
            records.append(record)
            for observer in observers:
                observer.on_frame(loop, step, record)
            writer.writerow(csv_row(record))
            if video is not None:
                t1 = time.perf_counter()
                response = getattr(step.track, "response", None)
                video.write(step.image, overlay_of(record, len(records) / loop_wall), response)
                video_wall += time.perf_counter() - t1
            if len(records) % 25 == 0:
                locked = sum(np.nan_to_num(r.iou) >= LOCK_IOU for r in records)
                bar.set_postfix(lock=f"{locked / len(records):.2f}", status=record.status,
                                fps=f"{len(records) / loop_wall:.1f}", refresh=False)
            bar.update(1)
            if getattr(step, "terminated", False):
                break
    return records, loop_wall, 1e3 * video_wall / max(1, len(records))


# ----------------------------------------------------------------------------- command line


def _option_pair(kind: str) -> Callable[[str], tuple[str, Any]]:
    """An argparse type reading ``KEY=VALUE`` (the value as YAML) for ``kind`` options."""
    def parse(text: str) -> tuple[str, Any]:
        key, sep, value = text.partition("=")
        if not sep or not key.strip():
            raise argparse.ArgumentTypeError(f"{kind} option must be KEY=VALUE, got {text!r}")
        return key.strip(), yaml.safe_load(value)
    return parse


def controller_argument(text: str) -> str:
    """An argparse type: a controller spec (:func:`envs.controller.check_controller_spec`)."""
    try:
        return check_controller_spec(text)
    except (ValueError, ImportError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _tracker_spec(text: str) -> str:
    """An argparse type: a tracker spec (:func:`adtrack.interface.check_spec`)."""
    try:
        return check_spec(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _run_command(args: argparse.Namespace) -> int:
    if args.out is not None and not args.out.strip():
        raise InvalidValue("--out is empty: give a run directory, e.g. --out runs/mine")
    options = RunOptions(scenario=args.scenario, tracker=args.tracker,
                         controller=args.controller, seed=args.seed,
                         out=None if args.out is None else Path(args.out), video=args.video,
                         resolution=args.resolution, duration_s=args.duration,
                         progress=not args.quiet, mavlink=args.mavlink, realtime=args.realtime,
                         mavlink_options=dict(args.mavlink_option),
                         controller_options=dict(args.controller_option),
                         tracker_options=dict(args.tracker_option))
    result = run(options)
    m = result.metrics
    first = "never" if m["first_loss_s"] is None else f"{m['first_loss_s']:.2f} s"
    verdict = "passed" if m["success"]["passed"] else "FAILED"
    print(f"{m['run']['scenario']}: lock {m['lock_fraction']:.3f}, mean IoU {m['mean_iou']:.3f}, "
          f"first loss {first}, camera {m['camera_fps']:.1f} fps; criteria {verdict}")
    print(f"results in {result.directory}")
    return 0


def _list_command(args: argparse.Namespace) -> int:
    from scenarios.schema import list_scenarios, schema_reference

    if args.schema:
        print(schema_reference())
        return 0
    rows = list_scenarios()
    width = max(len(name) for name, _ in rows)
    for name, description in rows:
        mark = " (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name:<{width}}  {description}{mark}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``run`` and ``scenarios`` sub-commands."""
    listing = subparsers.add_parser("scenarios", help="list the built-in scenarios",
                                    description="List the built-in scenarios (name, "
                                                "description).")
    listing.add_argument("--schema", action="store_true",
                         help="print the scenario file reference instead (Markdown: every key, "
                              "its allowed values, default, unit and meaning, from the "
                              "configs' field specs; the one in docs/scenarios.md)")
    listing.set_defaults(func=_list_command)

    parser = subparsers.add_parser(
        "run", help="run a scenario closed-loop (metrics, per-frame CSV, video)",
        description="Run a scenario closed-loop: camera -> tracker -> loss status -> "
                    "controller -> drone. Writes metrics.json, frames.csv, scenario.yaml and "
                    "(unless --no-video) video.mp4 into a new run directory.")
    parser.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                        help=f"built-in scenario name (see 'adtrack scenarios') or a .yaml "
                             f"path (default: {DEFAULT_SCENARIO})")
    parser.add_argument("--tracker", type=_tracker_spec, default=None, metavar="SPEC",
                        help=f"tracker: a preset ({', '.join(adtrack.PRESETS)}), an adapter "
                             f"(cv2_mil, dlib, static), module:factory or an installed "
                             f"plugin (docs/trackers.md; default: the scenario's)")
    parser.add_argument("--controller", type=controller_argument, default="ibvs",
                        help="ibvs: servo on the tracked box; oracle: the same servo on the "
                             "ground-truth box; policy:PATH: a learned policy, an "
                             "examples/train_ppo.py output folder (needs the rl extra) "
                             "(default: ibvs)")
    parser.add_argument("--seed", type=integer_at_least(0), default=None,
                        help="episode seed (default: the scenario's)")
    parser.add_argument("--out", default=None,
                        help="run directory (default: runs/<scenario>-<tracker>-<controller>-"
                             "seed<N>); an existing one is never overwritten: -2, -3, ... "
                             "is appended")
    parser.add_argument("--video", action=argparse.BooleanOptionalAction, default=True,
                        help="write video.mp4 with overlays (default: on)")
    parser.add_argument("--resolution", type=image_size, default=None, metavar="WxH",
                        help="camera resolution (default: the scenario's, 320x240)")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                        help="simulated duration (default: the scenario's)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--mavlink", metavar="URL", default=None,
                        help="MAVLink 2 bridge (docs/mavlink.md): setpoints as "
                             "SET_POSITION_TARGET_LOCAL_NED (BODY_NED, type_mask 1479), camera "
                             "tracking status, track commands; udpout:HOST:PORT, "
                             "udpin:HOST:PORT, tcp:HOST:PORT or tcpin:HOST:PORT")
    parser.add_argument("--realtime", action="store_true",
                        help="pace the run to wall time so that a MAVLink peer sees real "
                             "rates (needs a MAVLink url)")
    parser.add_argument("--mavlink-option", metavar="KEY=VALUE", type=_option_pair("MAVLink"),
                        action="append", default=[],
                        help="a MAVLink bridge setting (envs.mavlink.BridgeConfig field, "
                             "YAML value), e.g. component_id=100, signing_key_file=key.bin; "
                             "repeatable; needs a MAVLink url (--mavlink or the scenario's "
                             "mavlink.url)")
    parser.add_argument("--controller-option", metavar="KEY=VALUE", type=_option_pair("controller"),
                        action="append", default=[],
                        help="a controller setting (envs.servo.ServoConfig field, YAML value) "
                             "over the scenario's controller section, e.g. the autopilot's "
                             "limits vehicle_max_speed_mps=10, vehicle_max_lean_rad=0.52; "
                             "repeatable")
    parser.add_argument("--tracker-option", metavar="KEY=VALUE", type=_option_pair("tracker"),
                        action="append", default=[],
                        help="a tracker setting (YAML value): a TrackerConfig field for a "
                             "preset (e.g. learning_rate=0.02), a factory keyword argument "
                             "for any other tracker (e.g. search_scale=3); repeatable")
    parser.set_defaults(func=_run_command)


__all__ = ["RunObserver", "RunOptions", "RunResult", "clean_stale_partials", "configured_scenario",
           "default_run_dir", "register", "run", "scenario_record", "staged_directory"]
