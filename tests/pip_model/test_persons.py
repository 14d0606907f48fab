"""Groups of similar recordings stand in for persons nobody named (pip_model.persons)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pip_model.config import PIPConfig
from pip_model.errors import PIPValueError
from pip_model.persons import infer_persons, speed_adjusted_features
from pip_model.primitive import PeriodicInteractionPrimitive
from plant_models.gait import SpeedProfile, simulate_walk
from plant_models.population import draw_subjects

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "pip.toml"


def _people(n_persons: int, n_takes: int, seed: int = 0):
    """Features = the population's speed trend (larger than anyone's own offset) + a person's
    offset + a little noise; returns features, durations and the true persons."""
    rng = np.random.default_rng(seed)
    offsets = rng.normal(size=(n_persons, 12))
    person = np.repeat(np.arange(n_persons), n_takes)
    dur = rng.uniform(0.9, 1.6, size=person.size)
    trend = np.outer(dur - 1.2, 8.0 * rng.normal(size=12)) + np.outer((dur - 1.2) ** 2, 5.0 *
                                                                      rng.normal(size=12))
    x = trend + offsets[person] + 0.05 * rng.normal(size=(person.size, 12))
    return x, dur, person


def test_recordings_of_one_person_are_grouped_across_speeds():
    x, dur, person = _people(7, 4)
    labels = infer_persons(x, dur)
    # the partition is the persons' (numbering by first appearance, as the persons are listed)
    np.testing.assert_array_equal(labels, person)
    order = np.random.default_rng(3).permutation(person.size)
    relabelled = infer_persons(x[order], dur[order])
    same = relabelled[:, None] == relabelled[None, :]
    np.testing.assert_array_equal(same, person[order][:, None] == person[order][None, :])
    # without the speed trend removed, a person's takes at different speeds are not alike
    z = speed_adjusted_features(x, dur)
    assert np.allclose(z.std(axis=0), 1.0) and np.allclose(z.mean(axis=0), 0.0)


def test_a_connected_graph_or_too_few_recordings_leave_each_recording_alone():
    # evenly spaced on a line: every recording's two nearest neighbours chain them all
    x = np.arange(8.0)[:, None] ** 1.01
    np.testing.assert_array_equal(infer_persons(x, np.ones(8)), np.arange(8))
    np.testing.assert_array_equal(infer_persons(np.zeros((3, 2)), np.ones(3)), np.arange(3))
    with pytest.raises(PIPValueError, match="durations_s"):
        infer_persons(np.zeros((4, 2)), np.ones(3))
    with pytest.raises(PIPValueError, match="finite"):
        infer_persons(np.full((4, 2), np.nan), np.ones(4))


def test_fit_without_persons_infers_them_for_the_cv_shrinkage():
    """Walker recordings stripped of who walked them: the leave-one-person-out intensity from
    the inferred groups is the one the true persons give, not the leaky per-file one."""
    recs = [
        simulate_walk(s, SpeedProfile.constant(v), 20.0, 100.0, seed=10 * i + j)
        for i, s in enumerate(draw_subjects(5, 21))
        for j, v in enumerate((0.7, 1.0, 1.3))
    ]
    # the plain leave-one-person-out minimum shows the folds' leak most directly
    cfg = dataclasses.replace(PIPConfig.from_toml(CONFIG), control_cross_shrinkage="cv")
    anonymous = [dataclasses.replace(r, metadata={}) for r in recs]
    inferred = PeriodicInteractionPrimitive(cfg).fit(anonymous)
    by_person = PeriodicInteractionPrimitive(cfg).fit(recs)
    per_file = PeriodicInteractionPrimitive(cfg).fit(recs, groups=list(range(len(recs))))
    lam = {name: m.report_.control_cross_shrinkage["ankle_angle_deg"]
           for name, m in [("inferred", inferred), ("person", by_person), ("file", per_file)]}
    assert inferred.report_.persons_source == "inferred"
    assert by_person.report_.persons_source == "metadata" and by_person.report_.persons == 5
    assert per_file.report_.persons_source == "given" and per_file.report_.persons == 15
    assert 2 <= inferred.report_.persons <= 5
    assert lam["file"] < 0.5 * lam["person"], lam  # the leak the inference is for
    assert abs(lam["inferred"] - lam["person"]) < abs(lam["file"] - lam["person"]), lam
    assert "over 5 persons, metadata" in by_person.report_.format()
    # the 1-SE variant is a valid setting that round-trips through the config
    assert PIPConfig.from_dict(dataclasses.replace(cfg, control_cross_shrinkage="cv1se")
                               .to_dict()).control_cross_shrinkage == "cv1se"
