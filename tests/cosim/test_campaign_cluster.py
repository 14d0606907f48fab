"""Campaigns on a dask cluster of separate processes (a scheduler and a worker started here),
the system files and FMUs shipped to the worker."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time

import pytest
from campaign_texts import BIAS_SPEC, SOURCE_DELAY_SYSTEM

from cosim.campaign import expand, load_campaign, run_campaign, run_scenario
from cosim.errors import CosimRuntimeError
from cosim.shipping import (
    file_sha256,
    pack_system,
    project_fingerprint,
    shipped_name,
    unpack_system,
)

pytestmark = pytest.mark.fmu

SYS = SOURCE_DELAY_SYSTEM.replace("{source}", "fmus/CosimtestStepSource.fmu").replace(
    "{delay}", "fmus/CosimtestDelay.fmu")
SPEC = BIAS_SPEC.replace("AMPLITUDE", "3.0")


@pytest.fixture
def client_files(tmp_path, cosim_fmus):
    """A campaign whose system names its FMUs relative to itself, in the client's folder."""
    folder = tmp_path / "client"
    (folder / "fmus").mkdir(parents=True)
    for key in ("source", "delay"):
        shutil.copy(cosim_fmus[key], folder / "fmus")
    (folder / "system.toml").write_text(SYS, encoding="utf-8")
    (folder / "campaign.toml").write_text(SPEC, encoding="utf-8")
    return folder


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A dask scheduler and one worker, each its own process; yields (address, worker dir)."""
    tmp_path = tmp_path_factory.mktemp("cluster")
    sched_file = tmp_path / "scheduler.json"
    worker_dir = tmp_path / "worker"
    worker_dir.mkdir()
    common = ["--dashboard-address", ":0"]
    procs = [subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--scheduler-file", str(sched_file), *common],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert sched_file.is_file(), "the dask scheduler did not start"
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
             str(sched_file), "--nworkers", "1", "--nthreads", "1", "--local-directory",
             str(worker_dir), *common],
            cwd=worker_dir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        address = json.loads(sched_file.read_text())["address"]
        with Client(address, timeout=30) as client:
            client.wait_for_workers(1, timeout=60)
        yield address, worker_dir
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def _metrics(res):
    """Each scenario's tracking figures (the timings differ from run to run)."""
    return {r["id"]: {k: v for k, v in r["metrics"].items() if k.startswith("tracking_")}
            for r in res.records}


def test_a_scheduler_s_worker_runs_the_shipped_fmus(client_files, cluster, tmp_path):
    address, worker_dir = cluster
    spec = client_files / "campaign.toml"
    remote = run_campaign(spec, tmp_path / "remote", scheduler=address, progress=False)
    local = run_campaign(spec, tmp_path / "local", workers=1, processes=False, progress=False)
    assert remote.n_executed == 6 and remote.n_error == 0
    assert _metrics(remote) == _metrics(local)  # the same numbers, to the last digit
    client_hash = {name: file_sha256(client_files / "fmus" / name)
                   for name in ("CosimtestStepSource.fmu", "CosimtestDelay.fmu")}
    for rec in remote.records:
        for comp, fmu in rec["fmus"].items():
            # The worker ran its own copies (in its local directory), of the same bytes.
            assert fmu["path"].startswith(str(worker_dir)), (comp, fmu["path"])
            name = fmu["path"].rsplit("/", 1)[1].split("-", 1)[1]
            assert fmu["sha256"] == client_hash[name]
    for rec in local.records:  # a local cluster reads the client's files
        assert all(f["path"].startswith(str(client_files)) for f in rec["fmus"].values())
    # the shipped system document (its FMUs renamed) is the client's system to its digest
    assert ({rec["system"]["sha256"] for rec in remote.records}
            == {rec["system"]["sha256"] for rec in local.records})
    assert len({rec["system"]["sha256"] for rec in remote.records}) == 1
    # The record on disk names them too.
    on_disk = json.loads(next((tmp_path / "remote" / "scenarios").glob("*.json")).read_text())
    assert set(on_disk["fmus"]) == {"src", "dly"}


def test_without_shipping_the_workers_read_the_paths_given(client_files, cluster, tmp_path):
    address, _ = cluster
    res = run_campaign(client_files / "campaign.toml", tmp_path / "shared", scheduler=address,
                       progress=False, ship_files=False)
    assert res.n_error == 0
    assert all(f["path"].startswith(str(client_files))
               for rec in res.records for f in rec["fmus"].values())


def test_unpack_checks_the_shipped_files(client_files, tmp_path):
    entry, uploads = pack_system(client_files / "system.toml")
    assert set(entry["data"]["components"]) == {"src", "dly"}
    names = [entry["data"]["components"][c]["fmu"] for c in ("src", "dly")]
    assert sorted(names) == sorted(uploads) == sorted(entry["files"])
    for name, src in uploads.items():
        assert name == shipped_name(src, file_sha256(src))
    worker = tmp_path / "w"
    worker.mkdir()
    with pytest.raises(CosimRuntimeError, match="is not in the worker's directory"):
        unpack_system(entry, worker)
    for name, src in uploads.items():
        shutil.copy(src, worker / name)
    system = unpack_system(entry, worker, client_files / "system.toml")
    assert {c.fmu_path.parent for c in system.components} == {worker}
    assert system.path == client_files / "system.toml"
    first = sorted(uploads)[0]
    (worker / first).write_bytes((worker / first).read_bytes() + b"x")
    with pytest.raises(CosimRuntimeError, match="SHA-256"):
        unpack_system(entry, worker)


def test_a_worker_running_other_project_sources_fails_its_scenarios(client_files):
    sc = expand(load_campaign(client_files / "campaign.toml"))[0]
    ok = run_scenario(sc, project=project_fingerprint())
    assert ok["status"] == "ok" and ok["project"] == project_fingerprint()[:16]
    other = run_scenario(sc, project="0" * 64)
    assert other["status"] == "error" and "other project sources" in other["error"]
    assert other["metrics"] == {}
