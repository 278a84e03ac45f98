"""Hostile scenario files and run options (issue 16, defects 1 and 8): each is refused
quickly with a clear error naming the file or the option, never a hang or a traceback.

The table of these cases and what a user gets is docs/bad_input.md.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from scenarios.schema import (
    MAX_DEPTH,
    MAX_EXCERPT_CHARS,
    MAX_FILE_BYTES,
    ScenarioError,
    load_scenario,
    scenario_from_mapping,
)

#: 9 levels of 9 aliases each: 9**9 (387 million) values once expanded, ~400 bytes.
ALIAS_BOMB = "[&a [lol, lol, lol, lol, lol, lol, lol, lol, lol], " + ", ".join(
    f"&{name} [" + ", ".join([f"*{previous}"] * 9) + "]"
    for previous, name in zip("abcdefgh", "bcdefghi", strict=True)) + "]"


def refused(path: Path, text: str | bytes, budget_s: float = 5.0) -> ScenarioError:
    """Write ``text`` to ``path``, load it, and return the ScenarioError.

    ``budget_s`` (CPU seconds, so a loaded machine does not fail it) guards against a hang:
    expanding an alias bomb or parsing the deepest document would take minutes to hours.
    """
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    start = time.process_time()
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert time.process_time() - start < budget_s
    error = info.value
    assert error.source == str(path) and str(error).startswith(f"{path}: ")
    assert len(str(error)) < 600
    return error


@pytest.mark.parametrize("document", [
    f"description: x\nseed: {ALIAS_BOMB}\n",
    f"description: {ALIAS_BOMB}\n",
    f"description: x\ncontroller: {{gain: {ALIAS_BOMB}}}\n",
    f"description: x\ncontroller: {ALIAS_BOMB}\n",
    f"description: x\nmavlink: {{url: {ALIAS_BOMB}}}\n",
], ids=["seed", "description", "controller-key", "controller", "mavlink"])
def test_alias_bomb_is_refused_fast(tmp_path: Path, document: str) -> None:
    assert len(document) < 500
    error = refused(tmp_path / "bomb.yaml", document)
    assert "alias" in error.problem and "100,000 values" in error.problem


def test_alias_bomb_in_a_mapping_is_refused_fast() -> None:
    # The same shape built in Python (shared lists), passed to scenario_from_mapping.
    value: list[object] = ["lol"] * 9
    for _ in range(8):
        value = [value] * 9
    start = time.process_time()
    with pytest.raises(ScenarioError, match="alias bomb"):
        scenario_from_mapping({"description": "x", "seed": value})
    assert time.process_time() - start < 5.0  # a hang guard: the expansion takes minutes


def test_recursive_alias_is_refused(tmp_path: Path) -> None:
    error = refused(tmp_path / "loop.yaml", "description: x\nseed: &a [1, *a]\n")
    assert "contains itself" in error.problem


def test_aliases_within_the_bounds_still_work(tmp_path: Path) -> None:
    path = tmp_path / "anchors.yaml"
    path.write_text("description: x\ntargets:\n  - motion: &m {type: road, cruise_speed_mps: 4}\n"
                    "  - {kind: car, motion: *m}\n", encoding="utf-8")
    scenario = load_scenario(path)
    assert [t.motion.cruise_speed_mps for t in scenario.targets] == [4.0, 4.0]


@pytest.mark.parametrize("depth", [MAX_DEPTH + 1, 5000])
def test_deep_nesting_is_refused_not_a_recursion_error(tmp_path: Path, depth: int) -> None:
    error = refused(tmp_path / "deep.yaml", "description: x\nseed: " + "[" * depth +
                    "]" * depth + "\n")
    assert f"nested deeper than {MAX_DEPTH} levels" in error.problem


def test_deep_nesting_through_aliases_is_refused(tmp_path: Path) -> None:
    lines = ["description: x", "a0: &a0 [1]"] + [
        f"a{i}: &a{i} [*a{i - 1}]" for i in range(1, 20)]
    lines.append("seed: [[[[[[[[[[[[[[[[*a19]]]]]]]]]]]]]]]]")
    error = refused(tmp_path / "deep_alias.yaml", "\n".join(lines) + "\n")
    assert "nested deeper" in error.problem


def test_large_file_is_refused_before_parsing(tmp_path: Path) -> None:
    # 8 MiB: parsing it would take over a minute; the size alone refuses it.
    text = "description: x\nseed: [" + "1, " * (4 * 1024 * 1024) + "1]\n"
    error = refused(tmp_path / "huge.yaml", text)
    assert f"more than {MAX_FILE_BYTES:,}" in error.problem


def test_duplicate_keys_name_both_lines(tmp_path: Path) -> None:
    error = refused(tmp_path / "dup.yaml", "description: x\nseed: 1\ncamera:\n  width: 64\n"
                    "  height: 48\n  width: 96\n")
    assert error.problem == "duplicate key 'width' on line 6 (first on line 4)"
    error = refused(tmp_path / "dup2.yaml", "description: x\nseed: 1\nseed: 2\n")
    assert error.problem == "duplicate key 'seed' on line 3 (first on line 2)"


def test_merge_keys_may_be_overridden(tmp_path: Path) -> None:
    path = tmp_path / "merge.yaml"
    path.write_text("description: x\nbase: &cam {width: 64, height: 48}\n"
                    "camera: {<<: *cam, width: 96}\n".replace("base", "x-base"),
                    encoding="utf-8")
    # 'x-base' is not a schema key: the merge itself is fine, the unknown key is reported.
    with pytest.raises(ScenarioError, match="unknown key 'x-base'"):
        load_scenario(path)
    path.write_text("description: x\ncamera: {<<: {width: 64, height: 48}, width: 96}\n",
                    encoding="utf-8")
    assert (load_scenario(path).camera.width, load_scenario(path).camera.height) == (96, 48)


def test_non_utf8_file_names_the_file(tmp_path: Path) -> None:
    error = refused(tmp_path / "latin1.yaml", "description: caf\xe9\n".encode("latin-1"))
    assert error.problem == "not UTF-8 text: byte 0xe9 at offset 16 (line 1)"


def test_python_tags_run_no_code(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    error = refused(tmp_path / "evil.yaml", "description: !!python/object/apply:os.system "
                    f"['touch {marker}']\n")
    assert "not valid YAML" in error.problem and str(tmp_path / "evil.yaml") in error.problem
    assert not marker.exists()


def test_huge_integer_is_a_scenario_error(tmp_path: Path) -> None:
    error = refused(tmp_path / "int.yaml", "description: x\nseed: " + "9" * 5000 + "\n")
    assert "not valid YAML" in error.problem


@pytest.mark.parametrize("key, value", [
    ("seed", list(range(50_000))),
    ("seed", "x" * 200_000),
    ("description", {f"k{i}": i for i in range(20_000)}),
    ("duration_s", 10 ** 5000),
    ("world", {"preset": "y" * 100_000}),
    ("targets", [{"motion": {"type": ["z" * 100_000]}}]),
    ("x" * 100_000, 1),
], ids=["long-list", "long-string", "big-mapping", "huge-int", "long-choice", "long-tag",
        "long-key"])
def test_messages_show_a_bounded_excerpt(key: str, value: object) -> None:
    start = time.process_time()
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping({"description": "x", key: value}, source="big.yaml")
    assert time.process_time() - start < 5.0  # a hang guard: a full repr would take minutes
    error = info.value
    assert len(error.problem) < MAX_EXCERPT_CHARS + 60, error.problem
    assert len(error.path) < 100 and len(str(error)) < 1500


# ----------------------------------------------------------------------------- run options


@pytest.fixture
def no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if a run gets as far as building the closed loop."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run started simulating")

    monkeypatch.setattr("envs.loop.PursuitLoop", refuse)


def cli(*argv: str) -> int:
    from scenarios.cli import main

    return main(["run", "--quiet", "--no-video", "--duration", "0.04", *argv])


def test_empty_out_fails_before_simulating(no_simulation: None, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    for out in ("", "  ", ".", "/"):
        assert cli("--out", out) == 2
        err = capsys.readouterr().err
        assert err.startswith("adtrack run: error: --out ") and "Errno" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_mavlink_option_without_a_bridge_is_a_usage_error(
        no_simulation: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli("--out", str(tmp_path / "run"), "--mavlink-option", "component_id=100") == 2
    err = capsys.readouterr().err
    assert "--mavlink-option component_id" in err and "--mavlink URL" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out, reason", [
    ("notes.txt/run", "notes.txt is a file, not a folder"),
    ("notes.txt/deeper/run", "notes.txt is a file, not a folder"),
    ("x" * 300, "File name too long"),
])
def test_bad_out_paths_name_the_users_path(no_simulation: None, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str], out: str,
                                           reason: str) -> None:
    monkeypatch.chdir(tmp_path)
    Path("notes.txt").write_text("mine", encoding="utf-8")
    assert cli("--out", out) == 2
    err = capsys.readouterr().err
    assert err == f"adtrack run: error: cannot create the run directory {out}: {reason}\n"
    assert ".partial-" not in err and "Errno" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_stale_partials_are_cleaned_and_live_ones_kept(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import os

    from scenarios.runner import staged_directory

    gone = tmp_path / ".a.partial-4194305-k3j2"  # above any pid_max (2**22): never running
    live = tmp_path / f".b.partial-{os.getpid()}-x8y7"
    legacy = tmp_path / ".c.partial-abc123"  # older versions put no pid in the name
    for folder in (gone, live, legacy):
        folder.mkdir()
        (folder / "frames.csv").write_text("t\n", encoding="utf-8")
    with staged_directory(tmp_path / "a") as (tmp, _):
        assert tmp.name.startswith(f".a.partial-{os.getpid()}-")
    assert not gone.exists() and live.exists() and legacy.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([legacy.name, live.name, "a"])
    err = capsys.readouterr().err
    assert f"removed stale partial run folder {gone} (its process 4194305 is gone)" in err
    assert f"partial run folder {live} is kept: its process {os.getpid()} still runs" in err
    assert f"stale partial run folder {legacy}" in err and "remove it by hand" in err


def test_partial_of_a_killed_run_is_cleaned_by_the_next(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys

    from scenarios.runner import staged_directory

    child = ("import os, signal, sys\n"
             "from scenarios.runner import staged_directory\n"
             "with staged_directory(sys.argv[1]) as (tmp, _):\n"
             "    (tmp / 'frames.csv').write_text('t\\n')\n"
             "    os.kill(os.getpid(), signal.SIGKILL)\n")
    done = subprocess.run([sys.executable, "-c", child, str(tmp_path / "run")], timeout=60,
                          capture_output=True)
    assert done.returncode == -signal.SIGKILL, done.stderr
    [left] = tmp_path.iterdir()
    assert left.name.startswith(".run.partial-")
    with staged_directory(tmp_path / "run") as (tmp, _):
        (tmp / "metrics.json").write_text("{}", encoding="utf-8")
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


@pytest.mark.parametrize("key, value", [
    ("mavlink", {"url": "u" * 200_000}),
], ids=["mavlink-long-url"])
def test_rewrapped_messages_are_clipped(key: str, value: object) -> None:
    # what only the config can judge (a url it parses, limits between keys) is checked
    # by envs (BridgeConfig, ServoConfig), whose messages quote the value: the
    # ScenarioError clips them.
    with pytest.raises(ScenarioError, match=rf"^big\.yaml: {key}: rejected: ") as info:
        scenario_from_mapping({"description": "x", key: value}, source="big.yaml")
    assert len(info.value.problem) <= 4 * MAX_EXCERPT_CHARS + len("rejected: ")


@pytest.mark.parametrize("value, path", [
    ({"x" * 100_000: 1}, "controller.'xxxx"),
    ({"yaw_gain": list(range(50_000))}, "controller.yaw_gain"),
], ids=["controller-long-key", "controller-long-list"])
def test_controller_keys_are_reported_at_the_key_with_an_excerpt(value: object,
                                                                  path: str) -> None:
    # controller keys are checked against ServoConfig's field specs as the file is read
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping({"description": "x", "controller": value}, source="big.yaml")
    assert info.value.path.startswith(path)
    assert len(str(info.value)) <= 8 * MAX_EXCERPT_CHARS
