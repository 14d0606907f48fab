"""User mistakes in the commands' arguments are one line and exit code 2, before any work:
output paths (an existing file for a folder, a folder for a file), `data` into a folder with
recordings, duplicate or non-finite speeds, `evaluate`'s warm-up and baseline seconds,
`plant`'s numbers, `build-fmus`' model file; an OSError of a command is one line too."""

from __future__ import annotations

import json

import pytest

from cosim.cli import main
from pip_model.io import write_recording
from pip_model.synthetic import synthetic_recording


@pytest.fixture
def a_file(tmp_path):
    p = tmp_path / "afile.txt"
    p.write_text("not a folder\n")
    return p


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("argv", [
    ["data", "--subjects", "1", "--duration-s", "2", "--quiet", "--out"],
    ["build-fmus", "--only", "GaitSource", "--out"],
    ["bench", "--only", "inference", "--out"],
    ["plant", "--report"],
    ["experiment", "paper", "--quick", "--out"],
    ["demo", "--quiet", "--out"],
    ["campaign", "--spec", "nonexistent.toml", "--out"],
    ["run", "--system", "nonexistent.toml", "--out"],
])
def test_an_output_folder_that_is_a_file_is_refused_first(argv, a_file, capsys):
    assert main([*argv, str(a_file)]) == 2
    _one_line_error(capsys, str(a_file), "expected a folder, but it is an existing file")
    assert a_file.read_text() == "not a folder\n"


def test_an_output_folder_under_a_file_is_refused(a_file, capsys):
    assert main(["data", "--out", str(a_file / "sub"), "--subjects", "1", "--quiet"]) == 2
    _one_line_error(capsys, f"{a_file} is a file, not a folder")


def test_train_and_evaluate_refuse_a_folder_as_their_output_file(tmp_path, capsys):
    folder = tmp_path / "adir"
    folder.mkdir()
    # refused before the config, the model or a recording is read (none of them exists)
    assert main(["train", "--config", "none.toml", "--recordings", "none.csv",
                 "--out", str(folder)]) == 2
    _one_line_error(capsys, "--out", "expected a file name, but it is an existing folder")
    assert main(["evaluate", "--model", "none.npz", "--recordings", "none.csv",
                 "--json", str(folder)]) == 2
    _one_line_error(capsys, "--json", "existing folder")
    assert list(folder.iterdir()) == []


def test_an_os_error_of_a_command_is_one_line_with_exit_2(monkeypatch, tmp_path, capsys):
    import cosim.commands.run as run_command

    def fail(args):
        raise IsADirectoryError(21, "Is a directory", str(tmp_path / "x"))

    monkeypatch.setattr(run_command, "run", fail)
    assert main(["run", "--system", "s.toml", "--out", str(tmp_path)]) == 2
    line = _one_line_error(capsys, "pipcosim run: error:")
    assert line.endswith(f"{tmp_path / 'x'}: Is a directory")


# --------------------------------------------------------------------------- data


def _data(out, *extra):
    return main(["data", "--out", str(out), "--subjects", "1", "--duration-s", "2", "--quiet",
                 *extra])


def test_data_refuses_a_folder_with_recordings_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "d"
    assert _data(out, "--speeds", "0.9", "1.2") == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert _data(out, "--speeds", "1.0") == 2
    _one_line_error(capsys, str(out), "already has recordings", "--overwrite")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing touched

    assert _data(out, "--speeds", "1.0", "--overwrite") == 0
    manifest = json.loads((out / "manifest.json").read_text())
    listed = sorted(f["file"] for f in manifest["files"])
    assert listed == ["subject0_speed1.0.csv"]
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", *listed]


def test_data_refuses_a_folder_with_a_foreign_recording(tmp_path, capsys):
    out = tmp_path / "d"
    out.mkdir()
    (out / "mine.csv").write_text("time_s\n0\n")
    assert _data(out, "--speeds", "1.0") == 2
    _one_line_error(capsys, "mine.csv")
    assert _data(out, "--speeds", "1.0", "--overwrite") == 0
    err = capsys.readouterr().err
    assert "mine.csv" in err and "does not list them" in err  # kept, and said so
    assert (out / "mine.csv").is_file()


@pytest.mark.parametrize("speeds, needle", [
    (["0.9", "0.9"], "give the same file name tag 'speed0.9'"),
    (["0.9", "0.901"], "give the same file name tag 'speed0.9'"),
    (["nan"], "expected finite speeds > 0 m/s, got nan"),
    (["inf"], "expected finite speeds > 0 m/s, got inf"),
])
def test_data_refuses_duplicate_and_non_finite_speeds(tmp_path, capsys, speeds, needle):
    out = tmp_path / "d"
    assert _data(out, "--speeds", *speeds) == 2
    _one_line_error(capsys, "--speeds", needle)
    assert not out.exists()


# --------------------------------------------------------------------------- evaluate


@pytest.fixture(scope="module")
def small_model_and_recording(tmp_path_factory):
    from pip_model.config import PIPConfig
    from pip_model.primitive import PeriodicInteractionPrimitive
    from pip_model.synthetic import synthetic_config_dict

    d = tmp_path_factory.mktemp("eval")
    config = PIPConfig.from_dict(synthetic_config_dict(n_observed_extra=2, n_latent=2,
                                                       n_basis=10))
    recs = [synthetic_recording(s, n_observed_extra=2, n_latent=2) for s in range(3)]
    model = PeriodicInteractionPrimitive(config).fit(recs).save(d / "m.npz")
    rec = write_recording(d / "test.csv", synthetic_recording(100, n_strides=8,
                                                              n_observed_extra=2, n_latent=2))
    return model, rec


@pytest.mark.parametrize("extra, needle", [
    (["--warmup-s", "nan"], "--warmup-s: expected a finite number of seconds >= 0, got nan"),
    (["--warmup-s", "-1"], "--warmup-s: expected a finite number"),
    (["--warmup-s", "1000"], "--warmup-s 1000: not shorter than"),
    (["--baseline", "promp", "--baseline-seconds", "0.005"],
     "--baseline-seconds: expected a finite number of seconds longer than the warm-up"),
    (["--baseline", "promp", "--baseline-seconds", "-3"], "--baseline-seconds"),
    (["--baseline", "promp", "--baseline-seconds", "nan"], "got nan"),
    (["--baseline", "promp", "--baseline-seconds", "3.001"], "leaves no sample of"),
])
def test_evaluate_refuses_bad_times_before_streaming(small_model_and_recording, tmp_path,
                                                     capsys, extra, needle):
    model, rec = small_model_and_recording
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--model", str(model), "--recordings", str(rec), "--json",
                 str(out), *extra]) == 2
    _one_line_error(capsys, needle)
    assert not out.exists()


# --------------------------------------------------------------------------- plant, build-fmus


@pytest.mark.parametrize("extra, needle", [
    (["--walk-duration", "0"], "--walk-duration: expected a finite duration > 1 s"),
    (["--walk-duration", "nan"], "--walk-duration"),
    (["--latency-ms", "1", "nan"], "--latency-ms: expected finite latencies >= 0 ms"),
    (["--stiffness", "-5"], "--stiffness: expected a finite stiffness > 0"),
])
def test_plant_refuses_bad_numbers_before_the_analysis(tmp_path, capsys, extra, needle):
    out = tmp_path / "p"
    assert main(["plant", "--report", str(out), *extra]) == 2
    _one_line_error(capsys, needle)
    assert not out.exists()


def test_build_fmus_needs_a_model_only_for_the_controllers(tmp_path, capsys):
    out = tmp_path / "fmus"
    assert main(["build-fmus", "--only", "PipController", "--out", str(out)]) == 2
    _one_line_error(capsys, "--model", "needed to build ['PipController']")
    assert main(["build-fmus", "--only", "GaitSource", "--model", str(tmp_path / "none.npz"),
                 "--out", str(out)]) == 2
    _one_line_error(capsys, "--model: model file not found")
    assert main(["build-fmus", "--only", "Gait", "--out", str(out)]) == 2
    _one_line_error(capsys, "--only: unknown FMU names ['Gait']")
    assert not out.exists()


@pytest.mark.fmu
def test_build_fmus_builds_the_gait_source_without_a_model(tmp_path, capsys):
    out = tmp_path / "fmus"
    assert main(["build-fmus", "--only", "GaitSource", "--out", str(out)]) == 0
    assert list(json.loads(capsys.readouterr().out)) == ["GaitSource"]
    assert (out / "GaitSource.fmu").is_file()
