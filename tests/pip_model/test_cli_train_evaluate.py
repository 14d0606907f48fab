import json

import numpy as np

from cosim.cli import main
from pip_model.io import read_recording, write_recording
from pip_model.synthetic import synthetic_recording


def _config(tmp_path):
    path = tmp_path / "pip.toml"
    path.write_text(
        '[channels]\nobserved = ["angle", "velocity", "obs0", "obs1"]\n'
        'latent = ["lat0", "lat1"]\ncontrol = ["lat0"]\nphase = ["angle", "velocity"]\n'
        '[model]\nn_basis = 10\n[cycles]\nevent_channel = "angle"\n'
    )
    return path


def test_train_then_evaluate_with_the_baseline(tmp_path, capsys):
    recs = []
    for seed in range(4):
        rec = synthetic_recording(seed, n_strides=15, n_observed_extra=2, n_latent=2)
        recs.append(write_recording(tmp_path / f"r{seed}.csv", rec))
    model = tmp_path / "m.npz"
    assert (
        main(
            [
                "train",
                "--config",
                str(_config(tmp_path)),
                "--recordings",
                *map(str, recs[:3]),
                "--out",
                str(model),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "cycles used: " in out and "fit residual" in out
    report = json.loads((tmp_path / "m.npz.report.json").read_text())
    assert report["n_cycles_used"] >= 40 and report["n_recordings"] == 3
    result = tmp_path / "eval.json"
    assert (
        main(
            [
                "evaluate",
                "--model",
                str(model),
                "--recordings",
                str(recs[3]),
                "--json",
                str(result),
                "--baseline",
                "promp",
                "--baseline-seconds",
                "5",
            ]
        )
        == 0
    )
    doc = json.loads(result.read_text())
    for method in ("pip", "promp"):
        assert set(doc[method]["mae"]) == {"angle", "velocity", "obs0", "obs1", "lat0", "lat1"}
        assert doc[method]["phase_rmse_pct"] < 10
        assert {"mean", "p50", "p99"} <= set(doc[method]["step_us"])
    shares = doc["pip"]["status_share"]
    assert {"PHASE_EXTRAPOLATED", "MISSING_INPUT", "GATED", "CADENCE_RESET"} <= set(shares)
    assert all(0.0 <= v <= 1.0 for v in shares.values())
    # The recording has no gaps: its MISSING_INPUT samples are those on which the gate held
    # the phase sensors out (each of them also GATED).
    assert np.isfinite(read_recording(recs[3]).data).all()
    assert 0.0 < shares["MISSING_INPUT"] <= shares["GATED"]
    assert "status_share" not in doc["promp"]  # the baseline has no status bits
    assert doc["pip"]["mae"]["lat0"] < 1.5  # amplitude ~15: conditioned, not the prior
    assert np.isfinite(doc["promp"]["mae"]["lat0"])


def test_bad_inputs_exit_2_with_a_message(tmp_path, capsys):
    assert (
        main(
            [
                "train",
                "--config",
                str(tmp_path / "none.toml"),
                "--recordings",
                "x.csv",
                "--out",
                str(tmp_path / "m.npz"),
            ]
        )
        == 2
    )
    assert "config not found" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    bad.write_text("not a model")
    assert (
        main(
            [
                "evaluate",
                "--model",
                str(bad),
                "--recordings",
                "x.csv",
                "--json",
                str(tmp_path / "e.json"),
            ]
        )
        == 2
    )
    assert "not an .npz archive" in capsys.readouterr().err


def test_train_groups_recordings_by_person_from_file_names(tmp_path, capsys):
    cfg = tmp_path / "auto.toml"
    cfg.write_text(_config(tmp_path).read_text().replace(
        "[model]\n", '[model]\ncontrol_cross_shrinkage = "auto"\n'))
    paths = []
    for person in range(3):
        for take in range(2):
            # a person's two takes alike: twice the files, no more people
            rec = synthetic_recording(10 * person, n_strides=12, n_observed_extra=2, n_latent=2)
            paths.append(write_recording(tmp_path / f"subject{person}_take{take}.csv", rec))

    def train(*extra):
        out = tmp_path / "m.npz"
        code = main(["train", "--config", str(cfg), "--recordings", *map(str, paths),
                     "--out", str(out), *extra])
        report = json.loads((tmp_path / "m.npz.report.json").read_text()) if code == 0 else None
        return code, report

    code, by_file = train()
    assert code == 0
    code, by_person = train("--group-pattern", r"subject(\d+)_")
    assert code == 0
    assert "command cross-covariance shrinkage: lat0" in capsys.readouterr().out
    # 3 people, not 6 independent recordings: less is known between them
    assert by_person["control_cross_shrinkage"]["lat0"] > by_file["control_cross_shrinkage"]["lat0"]
    assert train("--group-pattern", r"person(\d+)")[0] == 2
    assert "does not match" in capsys.readouterr().err
    assert train("--group-pattern", "(")[0] == 2
    assert "not a valid regular expression" in capsys.readouterr().err


def test_train_takes_the_persons_from_the_manifest_beside_the_files(tmp_path, capsys):
    cfg = tmp_path / "auto.toml"
    cfg.write_text(_config(tmp_path).read_text().replace(
        "[model]\n", '[model]\ncontrol_cross_shrinkage = "auto"\n'))
    paths, files = [], []
    for person in range(3):
        for take in range(2):
            rec = synthetic_recording(10 * person, n_strides=12, n_observed_extra=2, n_latent=2)
            name = f"walk{2 * person + take}.csv"  # nothing in the name says who walked
            paths.append(str(write_recording(tmp_path / name, rec)))
            files.append({"file": name, "subject_id": person})
    manifest = tmp_path / "manifest.json"

    def train(*extra):
        code = main(["train", "--config", str(cfg), "--recordings", *paths,
                     "--out", str(tmp_path / "m.npz"), *extra])
        report = json.loads((tmp_path / "m.npz.report.json").read_text()) if code == 0 else None
        return code, report

    code, by_file = train()
    err = capsys.readouterr().err
    assert code == 0 and "persons are inferred" in err
    assert "no groups of similar recordings were found" in err  # and what to do about it
    # 3 persons x 2 takes: every file's two nearest neighbours reach another person, the graph
    # is connected, and the inference falls back to one person per file, saying so
    assert by_file["persons_source"] == "inferred: no groups found, one person per recording"
    assert by_file["persons"] == 6
    manifest.write_text(json.dumps({"files": files}))
    code, by_manifest = train()
    assert code == 0 and "persons: 3 (from manifest.json)" in capsys.readouterr().out
    code, by_pattern = train("--group-pattern", r"walk(\d)")  # the pattern overrides it
    assert code == 0 and "persons: 6 (from --group-pattern)" in capsys.readouterr().out
    assert by_pattern["control_cross_shrinkage"] == by_file["control_cross_shrinkage"]
    lam = "control_cross_shrinkage"
    assert by_manifest[lam]["lat0"] > by_file[lam]["lat0"]
    manifest.write_text(json.dumps({"files": [{"name": "walk0.csv"}]}))
    assert train()[0] == 2
    assert "not a recordings manifest" in capsys.readouterr().err
