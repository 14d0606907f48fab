"""Config values of the wrong type, non-finite or out of bounds are refused at load, with one
line naming the file and the key (they used to give TypeError / MemoryError tracebacks, errors
at fit time naming neither, or were accepted and silently changed behaviour)."""

import pytest

from pip_model.config import MAX_LOOKUP_SIZE, MAX_N_BASIS, PIPConfig
from pip_model.errors import PIPValueError

CHANNELS = (
    '[channels]\nobserved = ["a", "v", "p", "toe"]\nlatent = ["k", "m"]\ncontrol = ["k"]\n'
    'phase = ["a", "v"]\n'
)


def _load(tmp_path, text):
    path = tmp_path / "pip.toml"
    path.write_text(text)
    return PIPConfig.from_toml(path), path


def test_the_channels_alone_are_a_valid_config(tmp_path):
    cfg, _ = _load(tmp_path, CHANNELS)
    assert cfg.control == ("k",) and cfg.lookup_shape == (100, 100)
    assert PIPConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("section,line,key", [
    # wrong types (TypeError tracebacks before)
    ("model", 'ridge = "abc"', "ridge"),
    ("model", 'kappa = "a"', "kappa"),
    ("model", 'n_basis = "15"', "n_basis"),
    ("model", "n_basis = 12.5", "n_basis"),
    ("model", "lookup_shape = 5", "lookup_shape"),
    ("model", 'lookup_shape = ["a", "b"]', "lookup_shape"),
    ("model", "lookup_shape = [2.5, 3.7]", "lookup_shape"),
    ("model", "lookup_shape = [true, true]", "lookup_shape"),
    ("filter", 'forgetting_tau_s = "x"', "forgetting_tau_s"),
    ("filter", 'noise_scale = "3"', "noise_scale"),
    ("tracker", 'phase_gain = "0.1"', "phase_gain"),
    ("tracker", 'max_distance = "1"', "max_distance"),
    ("cycles", 'min_duration_s = "0.5"', "min_duration_s"),
    ("cycles", "event_channel = 3", "event_channel"),
    ("alignment", "feature_weights = 3", "feature_weights"),
    ("alignment", 'n_reference = "100"', "n_reference"),
    ("alignment", "normalise_per_cycle = 1", "normalise_per_cycle"),
    # NaN and inf (accepted before, changing behaviour)
    ("model", "ridge = nan", "ridge"),
    ("model", "ridge = inf", "ridge"),
    ("model", "kappa = inf", "kappa"),
    ("filter", "gate_sigma = nan", "gate_sigma"),
    ("filter", "forgetting_tau_s = nan", "forgetting_tau_s"),
    ("filter", "forgetting_interval_s = nan", "forgetting_interval_s"),
    ("filter", "distance_inflation = inf", "distance_inflation"),
    ("tracker", "max_distance = nan", "max_distance"),
    ("tracker", "spread_scale_pct = nan", "spread_scale_pct"),
    ("cycles", "max_gap_factor = nan", "max_gap_factor"),
    ("alignment", "penalty = nan", "penalty"),
    # no upper bound before: MemoryError at fit
    ("model", f"n_basis = {MAX_N_BASIS + 1}", "n_basis"),
    ("model", "n_basis = 100000", "n_basis"),
    ("model", "lookup_shape = [100000, 100000]", "lookup_shape"),
    ("model", f"lookup_shape = [100, {MAX_LOOKUP_SIZE + 1}]", "lookup_shape"),
    # misspelled channels, silently ignored before
    ("cycles", 'event_channel = "nope"', "event_channel"),
    ("tracker", 'toe_off_channel = "nope"', "toe_off_channel"),
    ("tracker", 'toe_off_channel = "k"', "toe_off_channel"),  # latent: never observed
])
def test_bad_values_are_refused_naming_the_file_and_key(tmp_path, section, line, key):
    with pytest.raises(PIPValueError) as info:
        _load(tmp_path, f"{CHANNELS}[{section}]\n{line}\n")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(tmp_path / "pip.toml"))
    assert f"[{section}] {key}:" in message or f"{key}:" in message
    assert "expected" in message and "got" in message


@pytest.mark.parametrize("channels,match", [
    ('observed = ["a", "v"]\nlatent = ["k"]\nphase = ["a", "v"]\n',
     r"channels.control: expected exactly one latent channel .* got \[\]"),
    ('observed = ["a", "v"]\nlatent = ["k"]\ncontrol = []\nphase = ["a", "v"]\n',
     "channels.control: expected exactly one"),
    ('observed = ["a", "v"]\nlatent = ["k", "m"]\ncontrol = ["k", "m"]\nphase = ["a", "v"]\n',
     "channels.control: expected exactly one"),
    ('observed = ["a", "v"]\nlatent = ["k"]\ncontrol = ["k", "k"]\nphase = ["a", "v"]\n',
     "channels.control: expected exactly one"),
    ('observed = ["a", "v"]\nphase = ["a", "v"]\n', "channels.control: expected exactly one"),
    ('observed = ["a", "v"]\nlatent = ["k"]\ncontrol = ["k"]\nphase = ["a", "a"]\n',
     "channels.phase: expected two different observed channels"),
    ('observed = ["a", "v", "p"]\nlatent = ["k"]\ncontrol = ["k"]\nphase = ["a", "v"]\n'
     'phase_fallback = ["p", "p"]\n', "channels.phase_fallback: expected two different"),
])
def test_channel_roles_are_checked(tmp_path, channels, match):
    with pytest.raises(PIPValueError, match=match):
        _load(tmp_path, f"[channels]\n{channels}")


def test_a_section_that_is_not_a_table_is_refused():
    doc = {"channels": {"observed": ["a", "v"], "latent": ["k"], "control": ["k"],
                        "phase": ["a", "v"]}, "model": "abc"}
    with pytest.raises(PIPValueError, match=r"\[model\]: expected a table, got 'abc'"):
        PIPConfig.from_dict(doc)


def test_event_and_toe_off_channels_may_name_config_channels_or_keep_their_defaults(tmp_path):
    cfg, _ = _load(tmp_path, CHANNELS)  # defaults absent from the config: the features are off
    assert cfg.cycles.event_channel == "heel_pressure_mbar"
    cfg, _ = _load(tmp_path, f'{CHANNELS}[cycles]\nevent_channel = "p"\n'
                             '[tracker]\ntoe_off_channel = "toe"\n')
    assert (cfg.cycles.event_channel, cfg.tracker.toe_off_channel) == ("p", "toe")
    assert PIPConfig.from_dict(cfg.to_dict()) == cfg


def test_the_fit_sees_no_unchecked_config_value(tmp_path):
    """kappa = "a" used to pass the config and fail in the fit with "could not convert string
    to float: 'a'", naming neither file nor key; now it never reaches the fit."""
    with pytest.raises(PIPValueError, match=r"pip.toml: kappa: expected a finite value > 0"):
        _load(tmp_path, f'{CHANNELS}[model]\nkappa = "a"\n')
