"""porosim.study on a dask.distributed LocalCluster: same results, and no case lost or
duplicated when a worker process is killed in the middle of a sweep."""

import functools
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import porosim
from porosim import study

distributed = pytest.importorskip("distributed")
cloudpickle = pytest.importorskip("cloudpickle")

MARKERS = None  # folder where _slow writes a file when a case starts and when it ends


def _slow(n, seed, markers, delay):
    tag = f"{n}_{seed}_{os.getpid()}"
    Path(markers, f"start_{tag}").touch()
    time.sleep(delay)
    out = study.example_quadrature(n, seed)
    Path(markers, f"end_{tag}").touch()
    return out


@pytest.fixture(scope="module")
def client():
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=50)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()
    cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def test_local_cluster_gives_the_in_process_result(client, tmp_path):
    knobs = {"n": [4, 16, 64], "rule": ["midpoint", "stratified"]}
    here = study.sweep(study.example_quadrature, knobs, seeds=2, reference=math.pi)
    there = study.sweep(study.example_quadrature, knobs, seeds=2, reference=math.pi,
                        client=client, path=tmp_path / "d.nc", warmup=True)
    for name in ("integral", "error", "status", "case_key"):
        np.testing.assert_array_equal(here[name].values, there[name].values)
    assert len(client.run(os.getpid)) == 2
    # finished on the cluster, resumed here: nothing is recomputed (the same wall times)
    resumed = study.sweep(study.example_quadrature, knobs, seeds=2, reference=math.pi, path=tmp_path / "d.nc")
    assert resumed.attrs["cases_reused"] == 12
    np.testing.assert_array_equal(resumed["wall_time"].values, there["wall_time"].values)


def test_a_worker_killed_mid_sweep_loses_and_duplicates_no_case(client, tmp_path):
    markers = tmp_path / "markers"
    markers.mkdir()
    case = functools.partial(_slow, markers=str(markers), delay=0.3)
    knobs = {"n": [4, 8, 16, 32, 64, 128]}
    pids = set(client.run(os.getpid).values())
    killed = []

    def kill_one_busy_worker():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            names = [p.name for p in markers.iterdir()]
            ended = {n[4:] for n in names if n.startswith("end_")}
            busy = [n[6:] for n in names if n.startswith("start_") and n[6:] not in ended]
            for tag in busy:
                pid = int(tag.rsplit("_", 1)[1])
                if ended and pid in pids:  # at least one case done, this one is running
                    os.kill(pid, signal.SIGKILL)
                    killed.append(tag)
                    return
            time.sleep(0.01)

    killer = threading.Thread(target=kill_one_busy_worker)
    killer.start()
    path = tmp_path / "k.nc"
    ds = study.sweep(case, knobs, seeds=2, reference=math.pi, client=client, path=path)
    killer.join()
    assert killed, "no worker was killed while running a case"
    n, seed, pid = map(int, killed[0].split("_"))
    # the killed case ran again elsewhere and is in the result once
    starts = [p.name for p in markers.iterdir() if p.name.startswith(f"start_{n}_{seed}_")]
    assert len(starts) >= 2 and not (markers / f"end_{killed[0]}").exists()
    assert (ds["status"] == 1).all() and ds.attrs["cases_finished"] == 12
    keys = ds["case_key"].values.ravel()
    assert len(set(keys)) == 12
    here = study.sweep(study.example_quadrature, knobs, seeds=2)
    np.testing.assert_array_equal(ds["integral"].values, here["integral"].values)
    saved = porosim.open_result(path)
    np.testing.assert_array_equal(saved["integral"].values, here["integral"].values)
    assert sorted(saved["case_key"].values.ravel()) == sorted(keys)


def test_a_scheduler_address_is_accepted(client):
    here = study.sweep(study.example_quadrature, {"n": [4, 16]})
    there = study.sweep(study.example_quadrature, {"n": [4, 16]}, client=client.scheduler.address)
    np.testing.assert_array_equal(there["integral"].values, here["integral"].values)
    assert client.status == "running"  # the caller's cluster is left alone


def test_a_case_that_raises_on_a_worker_is_recorded_and_a_bad_output_raises(client):
    ds = study.sweep(study.example_quadrature, {"n": [4, 0]}, client=client)
    assert list(ds["status"].values[:, 0]) == [1, -1]
    assert ds["message"].values[1, 0] == "ParameterError: n=0 is invalid: must be >= 1"
    with pytest.raises(porosim.ParameterError, match="must be a number"):
        study.sweep(_text, {"n": [1]}, client=client)


def _text(n, seed):
    return {"x": "text"}


def test_local_cluster_options_share_the_cores(monkeypatch):
    seen = {}

    class FakeCluster:
        def __init__(self, **kwargs):
            seen.update(kwargs)

    class FakeClient:
        def __init__(self, cluster):
            self.cluster = cluster

    monkeypatch.setattr(distributed, "LocalCluster", FakeCluster)
    monkeypatch.setattr(distributed, "Client", FakeClient)
    from porosim.study._dask import connect
    c, owned = connect("local", 1)
    assert owned == [c.cluster] and seen["n_workers"] == 1 and seen["threads_per_worker"] == 1
    assert seen["env"]["NUMBA_NUM_THREADS"] == str(os.cpu_count() or 1)
