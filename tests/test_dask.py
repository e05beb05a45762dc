"""calibrate_accelerometer across a dask.distributed cluster (a LocalCluster on loopback): every object
crosses process boundaries by pickle, and the results equal the local ones."""

import pickle

import dask.distributed as distributed
import numpy as np

import beetlecal as bc


def test_everything_public_pickles():
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(), seed=0)
    cal = bc.calibrate_accelerometer(raw, seed=0)
    for obj in (
        bc.Bas(seed=1),
        bc.Bsas(beetles=3, seed=2),
        bc.PAPER_TRUE_PARAMS,
        cal,
        bc.Bsas(seed=0).minimize(lambda x: float(x @ x), np.ones(2)),
    ):
        back = pickle.loads(pickle.dumps(obj))
        assert type(back) is type(obj)
        if isinstance(obj, bc.OptimizeResult):
            assert np.array_equal(back.x, obj.x) and back.history.tolist() == obj.history.tolist()
        else:
            assert back == obj


def calibrate_remote(raw, seed):
    return bc.calibrate_accelerometer(raw, preset=bc.PAPER_TRUE_PARAMS, seed=seed)


def test_calibrations_on_a_local_cluster_equal_local_ones():
    datasets = [bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(), seed=s) for s in range(4)]
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        futures = client.map(calibrate_remote, datasets, range(4))
        remote = client.gather(futures)
    for raw, seed, got in zip(datasets, range(4), remote, strict=True):
        local = calibrate_remote(raw, seed)
        assert np.array_equal(got.x, local.x)
        assert got.cost == local.cost
