import numpy as np
import pytest

from pip_model.config import PIPConfig
from pip_model.errors import PIPFileError, PIPValueError
from pip_model.io import Recording, read_recording, write_recording


def test_csv_round_trip_keeps_nan_events_and_phase(tmp_path):
    t = np.arange(5) * 0.01
    data = np.array([[1.0, 2.0], [np.nan, 3.0], [4.0, 5.0], [6.0, 7.0], [8.0, 9.0]])
    rec = Recording(t, data, ("a_deg", "b_dps"), np.array([1, 0, 0, 1, 0]), t * 10, "x")
    path = write_recording(tmp_path / "r.csv", rec)
    back = read_recording(path)
    assert back.channel_names == ("a_deg", "b_dps")
    assert np.allclose(back.time_s, t)
    assert np.array_equal(np.isnan(back.data), np.isnan(data))
    assert np.allclose(back.data[~np.isnan(data)], data[~np.isnan(data)])
    assert np.array_equal(back.gait_event, rec.gait_event)
    assert np.allclose(back.phase_pct, rec.phase_pct)


def test_opensim_mot_is_read(tmp_path):
    path = tmp_path / "walk.mot"
    path.write_text(
        "name walk\nnRows=3\nnColumns=3\ninDegrees=yes\nendheader\n"
        "time\tankle_angle_deg\tknee_angle_deg\n0.00\t1.0\t2.0\n0.01\t1.5\t2.5\n0.02\t2.0\t3.0\n"
    )
    rec = read_recording(path)
    assert rec.channel_names == ("ankle_angle_deg", "knee_angle_deg")
    assert np.allclose(rec.channel("knee_angle_deg"), [2.0, 2.5, 3.0])


@pytest.mark.parametrize(
    "text,match",
    [
        ("a,b\n1,2\n", "no 'time_s' column"),
        ("time_s,a\n0,1\n0,2\n", "strictly increasing"),
        ("time_s,a\n0,x\n", "not a number"),
        ("time_s,a\n0,1,2\n", "has 3 cells"),
        ("time_s,a\n", "no data rows"),
    ],
)
def test_bad_csv_files_name_the_problem(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(PIPFileError, match=match):
        read_recording(path)


def test_unknown_format_and_missing_file(tmp_path):
    with pytest.raises(PIPFileError, match="unknown recording format"):
        read_recording(tmp_path / "x.xlsx")
    with pytest.raises(PIPFileError, match="not found"):
        read_recording(tmp_path / "missing.csv")


def test_config_needs_only_channels_and_validates(tmp_path):
    path = tmp_path / "pip.toml"
    path.write_text(
        '[channels]\nobserved = ["a", "v", "p"]\nlatent = ["k"]\ncontrol = ["k"]\n'
        'phase = ["a", "v"]\n'
    )
    cfg = PIPConfig.from_toml(path)
    assert cfg.channel_names == ("a", "v", "p", "k") and cfg.n_basis == 15
    assert cfg.phase_fallback == ()
    assert PIPConfig.from_dict(cfg.to_dict()) == cfg
    with_fallback = PIPConfig.from_dict(
        {"channels": {"observed": ["a", "v", "p", "q"], "latent": ["k"], "control": ["k"],
                      "phase": ["a", "v"], "phase_fallback": ["p", "q"]}})
    assert with_fallback.phase_fallback == ("p", "q")
    assert PIPConfig.from_dict(with_fallback.to_dict()) == with_fallback
    for text, match in [
        ('[channels]\nobserved = ["a"]\nphase = ["a", "b"]\n', "channels.phase"),
        ('[channels]\nobserved = ["a", "b"]\nphase = ["a", "b"]\nlatent = ["k"]\n'
         'control = ["z"]\n', "control"),
        (
            '[channels]\nobserved = ["a", "b"]\nphase = ["a", "b"]\n[model]\nn_basiss = 3\n',
            "unknown keys",
        ),
        ('[channels]\nobserved = ["a", "b"]\nphase = ["a", "b"]\n[extra]\n', "unknown sections"),
        ('[channels]\nobserved = ["a", "b"]\nphase = ["a", "b"]\nphases = ["a", "b"]\n',
         r"\[channels\]: unknown keys \['phases'\]"),
        ('[channels]\nobserved = ["a", "b", "c"]\nphase = ["a", "b"]\nphase_fallback = ["c"]\n',
         "channels.phase_fallback: expected two different observed channels"),
        ('[channels]\nobserved = ["a", "b", "c"]\nphase = ["a", "b"]\n'
         'phase_fallback = ["b", "c"]\n', "other than channels.phase"),
        ('[channels]\nobserved = ["a", "b", "c"]\nphase = ["a", "b"]\n'
         'phase_fallback = ["c", "d"]\n', "channels.phase_fallback"),
        ('[channels]\nobserved = ["a", "b", "c"]\nphase = ["a", "b"]\nphase_fallback = "c"\n',
         "channels.phase_fallback: expected a list of names"),
        ('[channels]\nobserved = "ab"\nphase = ["a", "b"]\n',
         "channels.observed: expected a list of names"),
        ("not toml [", "not valid TOML"),
        (
            '[channels]\nobserved = ["a", "b"]\nphase = ["a", "b"]\n[filter]\nnoise_scale = 0\n',
            "noise_scale: expected a finite value > 0",
        ),
        (
            '[channels]\nobserved = ["a", "b"]\nphase = ["a", "b"]\n[tracker]\n'
            "acquisition_phase_gain = 1.5\n",
            "acquisition_phase_gain: expected a value in",
        ),
        (
            '[channels]\nobserved = ["a", "b"]\nphase = ["a", "b"]\n[model]\n'
            "control_cross_shrinkage = -0.1\n",
            "control_cross_shrinkage: expected a value in",
        ),
        (
            '[channels]\nobserved = ["a", "b"]\nphase = ["a", "b"]\n[model]\n'
            'control_cross_shrinkage = "sometimes"\n',
            "control_cross_shrinkage: expected a value in",
        ),
    ]:
        if "control =" not in text:  # each case is about another key
            text = text.replace("[channels]\n", '[channels]\nlatent = ["k"]\ncontrol = ["k"]\n')
        path.write_text(text)
        with pytest.raises((PIPValueError, PIPFileError), match=match):
            PIPConfig.from_toml(path)


def test_delayed_input_bounds_are_validated_and_round_trip():
    doc = {"channels": {"observed": ["a", "v", "p"], "latent": ["k"], "control": ["k"],
                        "phase": ["a", "v"]},
           "filter": {"delayed_input_bound_s": {"p": 0.07}}}
    cfg = PIPConfig.from_dict(doc)
    assert cfg.delayed_input_bounds().tolist() == [np.inf, np.inf, 0.07]
    assert PIPConfig.from_dict(cfg.to_dict()) == cfg
    for bounds, match in [({"p": 0.0}, r"delayed_input_bound_s.p: expected a value in \(0, "),
                          ({"p": 0.2}, "expected a value in"), ({"q": 0.05}, r"\['q'\] are not")]:
        doc["filter"]["delayed_input_bound_s"] = bounds
        with pytest.raises(PIPValueError, match=match):
            PIPConfig.from_dict(doc)
