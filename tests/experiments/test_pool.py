"""Where groups of trials run: local processes or a Ray cluster, the records the same either way."""

from __future__ import annotations

import sys

import pytest

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.experiments.evaluate import EvaluateSettings, TrialSpec, evaluate
from toolsense.experiments.pool import Backend, BackendError, run_groups
from toolsense.model import save_model

TINY = EvaluateSettings(world_preset="tiny")
SPECS = [TrialSpec("rice", 300.0, 0), TrialSpec("bread", 1.0, 1)]


def test_backends_are_checked_in_one_line() -> None:
    with pytest.raises(BackendError, match="field 'kind'"):
        Backend("slurm")
    with pytest.raises(BackendError, match="field 'address'"):
        Backend("local", "auto")


def test_local_groups_all_come_back() -> None:
    assert sorted(run_groups(pow, [(2, 3), (3, 2), (2, 5)], workers=2)) == [8, 9, 32]
    assert list(run_groups(pow, [], workers=2)) == []


def test_ray_not_installed_is_said_in_one_line(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray then raises ImportError
    with pytest.raises(BackendError, match=r'pip install "toolsense\[ray\]"'):
        list(run_groups(pow, [(2, 3)], workers=1, backend=Backend("ray")))


def test_a_study_on_ray_writes_the_records_the_local_pool_writes(tmp_path) -> None:
    ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install \"toolsense[ray]\")")
    model, _ = tiny_trained_model(tmp_path / "tiny")
    model_dir = save_model(model, tmp_path / "model")
    evaluate(model_dir, tmp_path / "local", SPECS, ("fast",), workers=2, settings=TINY)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        summary = evaluate(model_dir, tmp_path / "ray", SPECS, ("fast",), settings=TINY, backend=Backend("ray"))
    finally:
        ray.shutdown()
    assert summary["conditions"]["fast"]["valid"] == 2
    for spec in SPECS:
        name = f"fast/{spec.stem}.json"
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name
