"""Campaigns on the cosim test FMUs: expansion, results, failures recorded, re-runs skip."""

from __future__ import annotations

import csv
import json

import pytest
from campaign_texts import BIAS_SPEC, SOURCE_DELAY_SYSTEM

from cosim.campaign import expand, load_campaign, run_campaign, scale_fault, scenario_id
from cosim.errors import CosimValueError

pytestmark = pytest.mark.fmu

SYS = SOURCE_DELAY_SYSTEM


def _spec(write_system, tmp_path, bad="3.0"):
    write_system(SYS)
    p = tmp_path / "campaign.toml"
    p.write_text(BIAS_SPEC.replace("AMPLITUDE", bad), encoding="utf-8")
    return p


def _csv(path):
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_expand_ids_are_stable_and_distinct(write_system, tmp_path):
    spec = load_campaign(_spec(write_system, tmp_path))
    scs = expand(spec)
    # 2 amplitudes x (nominal + 1 fault x 2 severities)
    assert len(scs) == 6
    assert len({s["id"] for s in scs}) == 6
    assert [s["id"] for s in expand(load_campaign(spec.path))] == [s["id"] for s in scs]
    sev2 = [s for s in scs if s["severity"] == 2.0][0]
    assert sev2["fault"]["offset"] == 1.0
    assert sev2["start"] == {"src": {"amplitude": 1.0}}
    assert scenario_id({"a": 1, "b": 2}) == scenario_id({"b": 2, "a": 1})


def test_severity_mapping():
    assert scale_fault({"kind": "gain", "signal": "a.b", "factor": 1.5}, 2.0, 0.001)[
        "factor"] == 2.0
    assert scale_fault({"kind": "delay", "signal": "a.b", "delay_s": 0.003}, 0.5, 0.001)[
        "delay_s"] == pytest.approx(0.002)
    d = scale_fault({"kind": "dropout", "signal": "a.b", "start_s": 1.0, "end_s": 2.0}, 3.0, 1)
    assert d["end_s"] == 4.0
    assert scale_fault({"kind": "can_loss", "signal": "p", "probability": 0.6}, 2.0, 1)[
        "probability"] == 0.999
    with pytest.raises(CosimValueError, match="finite end_s"):
        scale_fault({"kind": "stuck", "signal": "a.b"}, 2.0, 0.001)


def test_campaign_results_errors_and_rerun(write_system, tmp_path):
    spec = _spec(write_system, tmp_path)
    # a component whose doStep fails at 0.05 s in half the scenarios: a failure only the run
    # finds (a spec mistake is refused before any scenario runs)
    write_system(SYS.replace("[[connections]]", '[components.cnt]\nfmu = "{counter}"\n'
                             "[[connections]]", 1))
    spec.write_text(spec.read_text().replace('"src.amplitude" = [1.0, 3.0]',
                                             '"cnt.fail_at_s" = [-1.0, 0.05]'))
    out = tmp_path / "out"
    res = run_campaign(spec, out, workers=1, processes=False, progress=False)
    assert res.n_executed == 6 and res.n_skipped == 0 and res.n_error == 3
    rows = _csv(out / "scenarios.csv")
    assert len(rows) == 6
    bad = [r for r in rows if r["cnt.fail_at_s"] == "0.05"]
    good = [r for r in rows if r["cnt.fail_at_s"] == "-1.0"]
    assert [r["status"] for r in bad] == ["error"] * 3
    assert all("component 'cnt': fmi2DoStep failed" in r["error"] for r in bad)
    assert [r["status"] for r in good] == ["ok"] * 3
    # delay_steps = 0 and Gauss-Seidel: dly.y == src.y exactly unless the bias is on; the bias
    # is on from t = 0.2 s to the stop time 0.5 s, rows 0.1..0.5 s count (41 rows, 30 biased)
    by_sev = {float(r["severity"]): r for r in good}
    assert float(by_sev[0.0]["tracking_rmse"]) == pytest.approx(0.0, abs=1e-12)
    assert float(by_sev[1.0]["tracking_max"]) == pytest.approx(0.5)
    assert float(by_sev[2.0]["tracking_max"]) == pytest.approx(1.0)
    assert float(by_sev[2.0]["tracking_mae"]) == pytest.approx(30 / 41 * 1.0)
    assert by_sev[0.0]["fault_kind"] == "none"
    files = sorted(p.stem for p in (out / "scenarios").glob("*.json"))
    assert files == sorted(r["id"] for r in rows)
    assert json.loads((out / "scenarios" / f"{bad[0]['id']}.json").read_text())[
        "status"] == "error"
    assert (out / "plots" / "degradation_bias.png").stat().st_size > 1000
    summary = (out / "summary.md").read_text()
    assert "errors: 3" in summary and "Failed scenarios" in summary

    again = run_campaign(spec, out, workers=1, processes=False, progress=False)
    assert again.n_executed == 0 and again.n_skipped == 6
    retry = run_campaign(spec, out, workers=1, processes=False, progress=False,
                         retry_errors=True)
    assert retry.n_executed == 3
    (out / "scenarios" / f"{good[0]['id']}.json").unlink()
    assert run_campaign(spec, out, workers=1, processes=False, progress=False).n_executed == 1


def test_campaign_on_two_worker_processes(write_system, tmp_path):
    spec = _spec(write_system, tmp_path)
    out = tmp_path / "out2"
    res = run_campaign(spec, out, workers=2, processes=True, progress=False)
    assert res.n_executed == 6 and res.n_error == 0
    pids = {r["pid"] for r in res.records}
    assert len(pids) >= 1
    rows = _csv(out / "scenarios.csv")
    assert {r["status"] for r in rows} == {"ok"}
    assert sorted({float(r["src.amplitude"]) for r in rows}) == [1.0, 3.0]


def test_spec_errors(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('system = "s.toml"\n[grid]\nfaults = [ { signal = "a.b", kind = "melt" } ]\n')
    with pytest.raises(CosimValueError, match=r"unknown fault kind 'melt'.*dropout"):
        load_campaign(p)
    p.write_text('system = "s.toml"\nbogus = 1\n')
    with pytest.raises(CosimValueError, match=r"unknown keys \['bogus'\]"):
        load_campaign(p)


SYS2 = """
[simulation]
step_size_s = 0.01
stop_time_s = 0.5
[components.a]
fmu = "{source}"
start = { amplitude = 2.0, step_time_s = 0.0, ramp_per_s = 1.0 }
[components.b]
fmu = "{source}"
start = { amplitude = 1.0, step_time_s = 0.0, ramp_per_s = 0.5 }
[components.da]
fmu = "{delay}"
[components.db]
fmu = "{delay}"
[[connections]]
from = "a.y"
to = "da.u"
[[connections]]
from = "b.y"
to = "db.u"
[metrics.ta]
kind = "tracking"
actual = "da.y"
reference = "a.y"
start_s = 0.1
[metrics.tb]
kind = "tracking"
actual = "db.y"
reference = "b.y"
start_s = 0.1
"""

GROUP_SPEC = """
system = "system.toml"
include_nominal = false
[grid]
faults = [
  { group = ["a.y", "b.y"], label = "device", kind = "bias", offset = 0.5, start_s = 0.2 },
  { signals = ["a.y", "b.y"], kind = "bias", offset = 0.5, start_s = 0.2 },
]
"""


def test_a_group_fault_hits_all_its_signals_in_one_scenario(write_system, tmp_path):
    write_system(SYS2)
    p = tmp_path / "campaign.toml"
    p.write_text(GROUP_SPEC, encoding="utf-8")
    scs = expand(load_campaign(p))
    assert [s["fault_signal"] for s in scs] == ["device", "a.y", "b.y"]
    res = run_campaign(p, tmp_path / "out", workers=1, processes=False, progress=False)
    assert res.n_error == 0
    by = {r["fault_signal"]: r for r in _csv(tmp_path / "out" / "scenarios.csv")}
    biased = {k: (float(r["ta_max"]), float(r["tb_max"])) for k, r in by.items()}
    assert biased["device"] == pytest.approx((0.5, 0.5))
    assert biased["a.y"] == pytest.approx((0.5, 0.0)) and biased["b.y"] == pytest.approx((0.0, 0.5))
    assert json.loads(by["device"]["fault_settings"]) == {"offset": 0.5}


def test_summary_keeps_dropout_modes_apart(write_system, tmp_path):
    write_system(SYS2)
    p = tmp_path / "campaign.toml"
    window = 'signal = "a.y", kind = "dropout", start_s = 0.2, end_s = 0.3'
    p.write_text('system = "system.toml"\ninclude_nominal = false\n[grid]\nfaults = [\n'
                 f'  {{ {window}, mode = "zero" }},\n  {{ {window}, mode = "hold" }},\n]\n',
                 encoding="utf-8")
    run_campaign(p, tmp_path / "out", workers=1, processes=False, progress=False)
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| dropout | a.y (zero) | base |" in summary
    assert "| dropout | a.y (hold) | base |" in summary


@pytest.mark.parametrize("fault, match", [
    ('{ group = ["a.y"], kind = "bias", offset = 1.0 }', "two or more signal names"),
    ('{ group = ["a.y", "a.y"], kind = "bias", offset = 1.0 }', "names a signal twice"),
    ('{ group = ["a", "b"], kind = "can_latency", latency_s = 0.01 }', "applies to a link"),
    ('{ group = ["a.y", "b.y"], label = "", kind = "bias", offset = 1.0 }', "label: expected"),
    ('{ signal = "a.y", label = "x", kind = "bias", offset = 1.0 }', "only a 'group' fault"),
    ('{ signal = "a.y", group = ["a.y", "b.y"], kind = "bias", offset = 1.0 }',
     "exactly one of 'signal', 'signals' and 'group'"),
])
def test_group_fault_errors(tmp_path, fault, match):
    p = tmp_path / "c.toml"
    p.write_text(f'system = "s.toml"\n[grid]\nfaults = [ {fault} ]\n')
    with pytest.raises(CosimValueError, match=match):
        load_campaign(p)


def test_a_resumed_campaign_that_mixes_fmu_versions_says_so(write_system, tmp_path):
    spec = _spec(write_system, tmp_path)
    out = tmp_path / "out_mixed"
    first = run_campaign(spec, out, workers=1, processes=False, progress=False)
    report = json.loads((out / "campaign.json").read_text())
    assert report["mixed_versions"] == []
    assert report["versions"]["src: CosimtestStepSource.fmu"] == {
        first.records[0]["fmus"]["src"]["sha256"][:16]: 6}
    assert sum(report["versions"]["project"].values()) == 6
    # One result as an FMU rebuilt since would have left it (another hash), then resumed.
    path = out / "scenarios" / f"{first.records[0]['id']}.json"
    rec = json.loads(path.read_text())
    rec["fmus"]["src"]["sha256"] = "f" * 64
    path.write_text(json.dumps(rec))
    again = run_campaign(spec, out, workers=1, processes=False, progress=False)
    assert again.n_skipped == 6
    report = json.loads((out / "campaign.json").read_text())
    assert report["mixed_versions"] == ["src: CosimtestStepSource.fmu"]
    assert report["versions"]["src: CosimtestStepSource.fmu"]["f" * 16] == 1
    assert "**Mixed versions**" in (out / "summary.md").read_text()


def test_a_resumed_campaign_after_a_change_of_the_system_file_says_so(write_system, tmp_path):
    spec = _spec(write_system, tmp_path)
    out = tmp_path / "out_system"
    first = run_campaign(spec, out, workers=1, processes=False, progress=False)
    digests = {rec["system"]["sha256"] for rec in first.records}
    assert len(digests) == 1
    report = json.loads((out / "campaign.json").read_text())
    assert report["mixed_versions"] == []
    assert report["versions"]["system: system.toml"] == {digests.pop(): 6}
    # the system file changed (the source's ramp) and one scenario run again: its result
    # comes from another system than the five kept
    write_system(SYS.replace("ramp_per_s = 1.0", "ramp_per_s = 2.0"))
    (out / "scenarios" / f"{first.records[0]['id']}.json").unlink()
    again = run_campaign(spec, out, workers=1, processes=False, progress=False)
    assert again.n_skipped == 5
    report = json.loads((out / "campaign.json").read_text())
    assert report["mixed_versions"] == ["system: system.toml"]
    assert sorted(report["versions"]["system: system.toml"].values()) == [1, 5]
    assert "change of the system file" in (out / "summary.md").read_text()


def test_the_system_digest_ignores_fmu_paths_only():
    from cosim.campaign import system_digest

    doc = {"simulation": {"step_size_s": 0.01}, "components": {"a": {"fmu": "x/a.fmu"}}}
    shipped = {"simulation": {"step_size_s": 0.01},
               "components": {"a": {"fmu": "0123abcd-a.fmu"}}}
    assert system_digest(doc) == system_digest(shipped)
    doc["components"]["a"]["start"] = {"k": 1.0}
    assert system_digest(doc) != system_digest(shipped)
