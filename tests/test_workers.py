"""One-thread settings for worker processes (adtrack.workers)."""

from __future__ import annotations

import multiprocessing
import os

import pytest

from adtrack.workers import ONE_THREAD_ENV, one_thread_children


def _child_environment() -> dict[str, str | None]:
    return {name: os.environ.get(name) for name in ONE_THREAD_ENV}


def test_children_start_with_one_thread_and_the_parent_is_restored(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", "8")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    with one_thread_children(), multiprocessing.get_context("spawn").Pool(1) as pool:
        seen = pool.apply(_child_environment)
    assert seen == {name: "1" for name in ONE_THREAD_ENV}
    assert os.environ["OMP_NUM_THREADS"] == "8"
    assert "MKL_NUM_THREADS" not in os.environ


def test_the_parent_is_restored_after_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    with pytest.raises(RuntimeError), one_thread_children():
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
        raise RuntimeError("worker start failed")
    assert os.environ["OPENBLAS_NUM_THREADS"] == "4"
