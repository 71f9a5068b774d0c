"""The paths chosen by size to keep a first run's compilation short give the same bits
as the others: a study's numbers must not depend on how long its trial is."""

import numpy as np
from conftest import make_case

from misalign.plant.tree import _kernels, _kinematics
from misalign.plant.tree._tree import evaluate_states


def _random_states(case, n):
    rng = np.random.default_rng(3)
    q = np.tile(case.prescribed_states(with_rates=False)[0][:1], (n, 1))
    q += rng.normal(scale=0.1, size=q.shape)
    v = rng.normal(scale=0.5, size=(n, case.tree.nv))
    return q, v


def test_threaded_pass_equals_one_range_bit_for_bit(protocol_motion, monkeypatch):
    case = make_case("fixed_axis", protocol_motion)
    system, tree = case.system, case.tree
    straps = [tree.bushing(system.hand_strap)]
    q, v = _random_states(case, 3 * _kinematics.THREAD_SAMPLES // 2 + 17)

    def loads():
        root = -1 if system.floating_base else tree.body(system.base_body)
        return evaluate_states(tree, q, v, straps, root_slot=root,
                               frame_slot=tree.frame(system.frame("exo_forearm_cuff")))

    monkeypatch.setattr(_kinematics.numba.config, "NUMBA_NUM_THREADS", 1)
    single = loads()
    # Thread ranges are split however many threads run; force two of them.
    monkeypatch.setattr(_kinematics.numba.config, "NUMBA_NUM_THREADS", 2)
    monkeypatch.setattr(_kinematics, "THREAD_SAMPLES", q.shape[0] // 3)
    threaded = loads()
    for name in ("generalized", "displacement", "force", "torque", "root_force",
                 "root_moment"):
        a, b = getattr(single, name), getattr(threaded, name)
        assert np.array_equal(a, b), name
        assert np.all(np.isfinite(a)) and np.abs(a).max() > 0.0, name


def test_numpy_fill_equals_compiled_fill_bit_for_bit(monkeypatch):
    rng = np.random.default_rng(5)
    n = 1000
    default_row = rng.normal(size=7)
    sources = tuple(rng.normal(size=n) for _ in range(3))
    columns = np.array([1, 4, 6], dtype=np.int64)
    scales = np.array([1.0, 1e-3, np.pi])
    filled = {}
    for rows in (n + 1, 1):  # above, then at or below the compiled path's threshold
        monkeypatch.setattr(_kernels, "COMPILED_FILL_ROWS", rows)
        out = np.empty((n, 7))
        _kernels.fill_columns(out, default_row, sources, columns, scales)
        filled[rows] = out
    assert np.array_equal(filled[n + 1], filled[1])
    assert np.array_equal(filled[1][:, 0], np.full(n, default_row[0]))
    assert np.array_equal(filled[1][:, 4], sources[1] * 1e-3)
