"""``pipcosim data`` and the normative data files."""

import json

import numpy as np
import pytest

from cosim.cli import main
from pip_model.io import read_recording
from plant_models import normative
from plant_models.channels import LATENT_CHANNELS, OBSERVED_CHANNELS
from plant_models.errors import PlantFileError


def test_data_command_writes_readable_recordings(tmp_path, capsys):
    out = tmp_path / "data"
    rc = main(["data", "--out", str(out), "--subjects", "2", "--speeds", "0.5", "1.3",
               "--duration-s", "6", "--seed", "3", "--quiet", "--plot"])
    assert rc == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert [f["file"] for f in manifest["files"]] == [
        "subject0_speed0.5.csv", "subject0_speed1.3.csv",
        "subject1_speed0.5.csv", "subject1_speed1.3.csv"]
    assert manifest["seed"] == 3 and manifest["sample_rate_hz"] == 100.0
    assert len(manifest["subjects"]) == 2 and "factors" in manifest["subjects"][0]
    rec = read_recording(out / "subject1_speed1.3.csv")
    assert set(OBSERVED_CHANNELS + LATENT_CHANNELS) <= set(rec.channel_names)
    assert rec.n_samples == 600 and abs(rec.sample_rate_hz - 100.0) < 1e-6
    assert rec.gait_event is not None and rec.gait_event.sum() >= 4
    assert rec.phase_pct is not None and np.all(np.isfinite(rec.phase_pct))
    assert (out / "overview.png").stat().st_size > 10_000
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["n_files"] == 4


def test_data_command_ramp_and_bad_input(tmp_path, capsys):
    rc = main(["data", "--out", str(tmp_path), "--subjects", "1", "--speed-profile",
               "ramp:0.6:1.3", "--duration-s", "4", "--quiet"])
    assert rc == 0
    assert len(list(tmp_path.glob("subject0_speed*.csv"))) == 1
    assert main(["data", "--out", str(tmp_path), "--duration-s", "0", "--quiet"]) == 2
    assert "duration" in capsys.readouterr().err
    assert main(["data", "--out", str(tmp_path), "--speeds", "-1", "--quiet"]) == 2
    assert "--speeds: expected finite speeds > 0 m/s" in capsys.readouterr().err


def test_vendored_copy_equals_shared_source():
    path = normative.find_normative_file()
    if path is None:
        pytest.skip("shared/data/normative not present beside the repository")
    full = normative.load_normative_file(path)
    vend = normative.load_normative_file(normative.VENDORED_PATH)
    for var in normative.VARIABLES:
        np.testing.assert_array_equal(full.mean[var], vend.mean[var])
        np.testing.assert_array_equal(full.sd[var], vend.sd[var])
    assert "CC-BY-SA" in json.loads(normative.VENDORED_PATH.read_text())["_licence"]


def test_normative_validation_and_env(tmp_path, monkeypatch):
    bad = tmp_path / "Schwartz2008.json"
    bad.write_text(json.dumps({"Schwartz2008": {"Free": {}}}))
    with pytest.raises(PlantFileError, match="missing or malformed"):
        normative.load_normative_file(bad)
    monkeypatch.setenv(normative.ENV_VAR, str(tmp_path / "nowhere"))
    with pytest.raises(PlantFileError, match=normative.ENV_VAR):
        normative.find_normative_file()
    w = normative.class_weights([0.17, 0.365, 0.9])
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    assert normative.speed_class_of(0.43) == "Free"
