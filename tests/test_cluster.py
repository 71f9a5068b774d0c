"""The local Dask cluster's settings and shutdown, and the d2 models sent to the workers.

Real clusters (LocalCluster worker processes) and the real engine: what is checked is
what a study relies on, not Dask's internals."""

import os
import pickle
import sys
import tomllib
from pathlib import Path

import pytest

from misalign import case_run
from misalign.distributed import CLUSTER_CONFIG, Cluster

STUDY = """
name = "cluster"
seed = 3
designs = ["fixed_axis", "passive_slider"]
level = "quasi-static"
[trajectories]
duration_s = 4.0
cycles = 1
sample_rate_hz = 50.0
[cohort]
subjects = 2
[sweep]
"hand_strap.stiffness_n_per_mm" = [1.0, 2.0]
"""


def _config():
    import dask
    return {key: dask.config.get(key) for key in CLUSTER_CONFIG}


def test_local_workers_run_with_the_cluster_settings():
    with Cluster(workers=1) as cluster:
        cluster.wait_for_workers(1)
        (seen,) = cluster.client.run(_config).values()
    assert seen == CLUSTER_CONFIG


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread nice values")
def test_stopping_workers_drop_to_low_priority_and_close_waits_for_them():
    from misalign.distributed import _stop_at_low_priority
    cluster = Cluster(workers=2).__enter__()
    try:
        cluster.wait_for_workers(2)
        pids = [nanny.pid for nanny in cluster.cluster.workers.values()]
        assert len(pids) == 2 and all(os.getpriority(os.PRIO_PROCESS, p) == 0 for p in pids)
        _stop_at_low_priority(cluster.cluster)
        for pid in pids:
            threads = [int(tid) for tid in os.listdir(f"/proc/{pid}/task")]
            assert len(threads) > 1
            assert {os.getpriority(os.PRIO_PROCESS, tid) for tid in threads} == {19}
        assert os.getpriority(os.PRIO_PROCESS, 0) == 0  # this process keeps its own
        cluster.close_in_background()
    finally:
        cluster.close()
    # close() returned only once the background close had stopped every worker.
    assert not any(_alive(pid) for pid in pids)
    assert cluster.client is None and cluster.cluster is None


def _rows(context, cases):
    # Per-process caches cleared: each context computes its subjects' motions itself.
    case_run._MOTIONS.clear()
    case_run._TUNED.clear()
    return case_run.evaluate_batch(context, cases)


def test_the_workers_d2_models_carry_their_domain_and_give_the_same_rows():
    from misalign.cases import grid_cases
    from misalign.cohort_study import study_context, with_d2_models
    from misalign.d2.domain import D2Domain
    from misalign.study_file import parse_study
    study = parse_study(tomllib.loads(STUDY), Path("cluster.toml"))
    plain = study_context(study, {})
    # As a worker receives it: pickled, the domain computed in this process.
    shipped = pickle.loads(pickle.dumps(with_d2_models(plain, study)))
    (name,) = study.d2_models
    assert isinstance(vars(shipped.d2_models[name])["_domain"], D2Domain)
    cases = grid_cases(study)
    assert len(cases) == 8
    assert _rows(shipped, cases) == _rows(plain, cases)
