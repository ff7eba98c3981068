"""The OSQP path problem: objective assembly, bounds and half-plane updates, rebuilds, pool."""
from cfs_planner.core.feasible_set import HalfPlanes
from cfs_planner.core.qp import PathQP, QPPool
from hypothesis import given, settings, strategies as st
import numpy as np
import osqp
import pytest


def direct_objective(start, x, goal, ref, a, b, c, weights=None):
    """Evaluate the objective term by term, independently of the module."""
    z = [np.asarray(start)] + list(x) + [np.asarray(goal)]
    total = 0.0
    for i in range(1, len(z)):
        w = 1.0 if weights is None else weights[i - 1]
        total += a * w * float(np.sum((z[i] - z[i - 1]) ** 2))
    for i in range(len(x)):
        total += b * float(np.sum((x[i] - ref[i]) ** 2))
    for i in range(1, len(z) - 1):
        total += c * float(np.sum((z[i + 1] - 2 * z[i] + z[i - 1]) ** 2))
    return total


def halfplanes(segments, normals, offsets):
    segments = np.asarray(segments, dtype=np.int64)
    order = np.argsort(segments, kind='stable')
    k = len(segments)
    normals = np.asarray(normals, dtype=float).reshape(k, 2)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    return HalfPlanes(segments[order], np.zeros(k, dtype=np.int64), normals[order],
                      np.asarray(offsets, dtype=float)[order], np.zeros(k),
                      np.zeros(k, dtype=bool))


NONE = halfplanes([], np.zeros((0, 2)), [])


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 9), st.floats(0.1, 3.0), st.floats(0.0, 2.0), st.floats(0.0, 2.0),
       st.booleans(), st.integers(0, 2**31 - 1))
def test_objective_matches_a_direct_evaluation(n, a, b, c, weighted, seed):
    rng = np.random.default_rng(seed)
    start, goal = rng.normal(size=2), rng.normal(size=2)
    qp = PathQP(start, goal, n, a, b, c, [-10, -10], [10, 10])
    weights = rng.uniform(0.05, 20.0, size=n + 1) if weighted else None
    qp.set_length_weights(weights)
    x = rng.normal(size=(n, 2))
    ref = rng.normal(size=(n, 2))
    assert qp.objective(x, ref) == pytest.approx(
        direct_objective(start, x, goal, ref, a, b, c, weights), rel=1e-12, abs=1e-12)
    if weighted:   # and back to the seed's squared lengths
        qp.set_length_weights(None)
        assert qp.objective(x, ref) == pytest.approx(
            direct_objective(start, x, goal, ref, a, b, c), rel=1e-12, abs=1e-12)


def test_weighted_lengths_space_the_unconstrained_points_inversely_to_the_weights():
    # Minimising sum w_i d_i^2 with sum d_i fixed gives d_i proportional to 1 / w_i: the
    # weights reach the solver (a set-up kept from before the change would space evenly).
    start, goal = np.array([0.0, 0.0]), np.array([7.0, 0.0])
    qp = PathQP(start, goal, 2, 1.0, 0.0, 0.0, [-10, -10], [10, 10])
    ref = np.array([[1.0, 0.5], [2.0, -0.5]])
    assert qp.solve(ref, NONE, 100.0).ok
    qp.set_length_weights([4.0, 2.0, 1.0])      # spacings 1 : 2 : 4 of the 7 m
    sol = qp.solve(ref, NONE, 100.0)
    assert sol.ok
    np.testing.assert_allclose(sol.x, [[1.0, 0.0], [3.0, 0.0]], atol=1e-4)


@pytest.mark.parametrize('c', [0.0, 0.5])
def test_unconstrained_solution_is_the_evenly_spaced_straight_line(c):
    start, goal = np.array([0.0, 0.0]), np.array([6.0, 3.0])
    n = 5
    qp = PathQP(start, goal, n, 1.0, 0.0, c, [-10, -10], [10, 10])
    ref = np.random.default_rng(1).uniform(-2, 2, size=(n, 2))
    sol = qp.solve(ref, NONE, 100.0)
    assert sol.ok and sol.status == 'solved'
    expect = start + np.arange(1, n + 1)[:, None] / (n + 1) * (goal - start)
    np.testing.assert_allclose(sol.x, expect, atol=1e-4)
    assert sol.objective == pytest.approx(qp.objective(sol.x, ref), rel=1e-6)


def test_bounds_update_changes_the_solution():
    # Regression for the osqp 1.x pitfall: l and u must be updated together.
    start, goal = np.array([0.0, 5.0]), np.array([10.0, 5.0])
    n = 9
    ref = np.linspace(start, goal, n + 2)[1:-1]
    qp = PathQP(start, goal, n, 1.0, 0.1, 0.0, [0, 0], [10, 10])
    first = qp.solve(ref, NONE, 100.0)
    assert np.allclose(first.x[:, 1], 5.0, atol=1e-4)
    qp.upper = np.array([10.0, 4.0])        # the box drops below the line
    second = qp.solve(ref, NONE, 100.0)
    assert second.ok
    assert np.all(second.x[:, 1] <= 4.0 + 1e-6)
    np.testing.assert_allclose(second.x[:, 1], 4.0, atol=1e-4)
    qp.upper = np.array([10.0, 10.0])
    third = qp.solve(ref, NONE, 100.0)
    np.testing.assert_allclose(third.x, first.x, atol=1e-4)


def test_trust_region_bounds_every_move():
    start, goal = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    n = 4
    ref = np.array([[2.0, 3.0], [4.0, 3.0], [6.0, 3.0], [8.0, 3.0]])
    qp = PathQP(start, goal, n, 1.0, 0.0, 0.0, [-20, -20], [20, 20])
    sol = qp.solve(ref, NONE, 0.5)
    assert sol.ok
    assert np.max(np.abs(sol.x - ref)) <= 0.5 + 1e-4
    np.testing.assert_allclose(sol.x[:, 1], 2.5, atol=1e-4)   # pulled down as far as allowed


def test_half_planes_constrain_both_ends_of_their_segment_and_then_release():
    start, goal = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    n = 3
    ref = np.array([[1.0, 1.0], [2.0, 1.5], [3.0, 1.0]])
    qp = PathQP(start, goal, n, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    # Segment 1 joins points 1 and 2 (interior indices 0 and 1): both must have y >= 1.
    hp = halfplanes([1], [[0.0, 1.0]], [1.0])
    sol = qp.solve(ref, hp, 10.0)
    assert sol.ok
    assert sol.x[0, 1] >= 1.0 - 1e-4 and sol.x[1, 1] >= 1.0 - 1e-4
    assert sol.x[2, 1] < 0.9                 # point 3 is not constrained by segment 1
    # Segment 0 joins the fixed start and point 1: only point 1 is constrained.
    ref = np.array([[0.5, 1.5], [2.0, 1.5], [3.0, 1.0]])
    hp = halfplanes([0], [[-1.0, 1.0]], [0.5])
    sol = qp.solve(ref, hp, 10.0)
    assert sol.ok
    assert -sol.x[0, 0] + sol.x[0, 1] >= 0.5 * np.sqrt(2.0) - 1e-4
    # No half-planes: the inactive slots really are inactive.
    sol = qp.solve(ref, NONE, 10.0)
    fresh = PathQP(start, goal, n, 1.0, 0.1, 0.0, [-10, -10], [10, 10]).solve(ref, NONE, 10.0)
    np.testing.assert_allclose(sol.x, fresh.x, atol=1e-4)
    assert sol.x[0, 1] < 0.9


def test_more_half_planes_than_slots_rebuilds_and_honours_all():
    start, goal = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    n = 3
    ref = np.array([[1.0, 10.0], [2.0, 10.0], [3.0, 10.0]])
    qp = PathQP(start, goal, n, 1.0, 0.1, 0.0, [-20, -20], [20, 20], slots=1)
    angles = np.linspace(0.5, np.pi - 0.5, 6)
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    hp = halfplanes([2] * 6, normals, [1.0] * 6)
    builds = qp.rebuilds
    sol = qp.solve(ref, hp, 10.0)
    assert qp.rebuilds == builds + 1 and qp.slots >= 6
    assert sol.ok
    for point in (sol.x[1], sol.x[2]):
        assert np.all(normals @ point >= 1.0 - 1e-6)


def test_alternating_plans_keep_the_room_they_needed():
    # Plans that need many rows at the start of the path, then at its end, then again at
    # the start (a pooled problem on a map): the problem grows once for each place and is
    # not set up again after that; every answer still honours its half-planes.
    start, goal = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    n = 9
    ref = np.stack([np.linspace(1.0, 9.0, n), np.full(n, 30.0)], axis=1)   # satisfies all
    qp = PathQP(start, goal, n, 1.0, 0.1, 0.0, [-40, -40], [40, 40], slots=1)
    angles = np.linspace(0.5, np.pi - 0.5, 6)
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    near_start = halfplanes([1] * 6, normals, [1.0] * 6)
    near_goal = halfplanes([n - 1] * 6, normals, [1.0] * 6)
    builds = qp.rebuilds
    for k in range(6):
        hp = near_start if k % 2 == 0 else near_goal
        seg = 1 if k % 2 == 0 else n - 1
        sol = qp.solve(ref, hp, 10.0)
        assert sol.ok
        for point in (sol.x[seg - 1], sol.x[seg]):
            assert np.all(normals @ point >= 1.0 - 1e-6)
    assert qp.rebuilds == builds + 2


def test_violated_reference_gets_slack_and_is_pushed_out():
    start, goal = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    ref = np.array([[2.0, 0.5]])
    qp = PathQP(start, goal, 1, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    # The reference violates y >= 1: the slack is free, but the penalty moves the point out
    # (nearly: the quadratic penalty leaves force / penalty_quadratic = 3 / 1000).
    hp = halfplanes([0], [[0.0, 1.0]], [1.0])
    sol = qp.solve(ref, hp, 10.0)
    assert sol.ok
    assert sol.x[0, 1] == pytest.approx(0.997, abs=1e-4)
    assert qp.slack[0] == pytest.approx(0.003, abs=1e-4)
    # Below soft_above the same miss is corrected exactly.
    sol = qp.solve(ref, hp, 10.0, soft_above=0.6)
    assert sol.x[0, 1] >= 1.0 - 1e-4 and qp.slack[0] < 1e-6
    # Contradictory half-planes (y >= 1 and y <= -1): still solvable, with a slack.
    hp = halfplanes([0, 0], [[0.0, 1.0], [0.0, -1.0]], [1.0, 1.0])
    sol = qp.solve(ref, hp, 10.0)
    assert sol.ok and qp.slack[0] >= 1.0 - 1e-4     # one slack relaxes both


def test_satisfied_reference_keeps_its_half_planes_hard():
    start, goal = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    ref = np.array([[2.0, 1.5]])
    # A penalty so small that a slack would be cheaper than the detour, if it were allowed.
    qp = PathQP(start, goal, 1, 1.0, 0.0, 0.0, [-10, -10], [10, 10], penalty=1e-3)
    hp = halfplanes([0], [[0.0, 1.0]], [1.0])
    sol = qp.solve(ref, hp, 10.0)
    assert sol.ok
    assert sol.x[0, 1] >= 1.0 - 1e-4 and qp.slack[0] == pytest.approx(0.0, abs=1e-9)


def test_pool_reuses_a_problem_with_new_ends_and_bounds():
    pool = QPPool()
    qp = pool.acquire([0, 0], [4, 0], 3, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    pool.release(qp)
    again = pool.acquire([0, 1], [4, 1], 3, 1.0, 0.1, 0.0, [-10, -10], [10, 0.5])
    assert again is qp
    ref = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    sol = again.solve(ref, NONE, 10.0)
    np.testing.assert_allclose(sol.x[:, 1], 0.5, atol=1e-4)
    other = pool.acquire([0, 1], [4, 1], 3, 1.0, 0.2, 0.0, [-10, -10], [10, 10])
    assert other is not qp          # different weights: a new problem


def test_osqp_is_set_up_by_the_first_solve_with_its_values():
    """A new problem's first step (set up with it) answers as one set up earlier would."""
    start, goal = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    ref = np.array([[1.0, 1.5], [2.0, 1.5], [3.0, 1.5]])
    hp = halfplanes([1, 2], [[0.0, 1.0], [0.1, 1.0]], [1.0, 1.2])
    new = PathQP(start, goal, 3, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    assert new._solvers == {False: None, True: None}      # nothing set up yet
    first = new.solve(ref, hp, 10.0)
    # The same step on a problem set up (and factorised) by an unconstrained solve first.
    used = PathQP(start, goal, 3, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    assert used.solve(ref, NONE, 10.0).ok
    used.set_ends(start, goal)                            # a new plan's start, as `new`
    again = used.solve(ref, hp, 10.0)
    assert first.ok and again.ok and first.iterations == again.iterations
    np.testing.assert_allclose(first.x, again.x, atol=1e-9)
    assert first.x[0, 1] >= 1.0 - 1e-6 and 0.1 * first.x[2, 0] + first.x[2, 1] >= 1.2 - 1e-6
    # A plan whose first step is soft sets up the soft form alone.
    soft = PathQP(start, goal, 3, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    assert soft.solve(ref, halfplanes([1], [[0.0, 1.0]], [2.0]), 10.0).soft
    assert soft._solvers[False] is None and soft._solvers[True] is not None


def test_osqp_raising_is_a_failed_solution_and_the_next_solve_recovers(monkeypatch):
    start, goal = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    ref = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    qp = PathQP(start, goal, 3, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    real = osqp.OSQP.solve

    def raising(self, *args, **kwargs):
        raise RuntimeError('workspace allocation failed')
    monkeypatch.setattr(osqp.OSQP, 'solve', raising)
    sol = qp.solve(ref, NONE, 10.0)
    assert not sol.ok and not sol.usable
    assert 'workspace allocation failed' in sol.status
    monkeypatch.setattr(osqp.OSQP, 'solve', real)
    again = qp.solve(ref, NONE, 10.0)
    assert again.ok and np.all(np.isfinite(again.x))


def test_a_half_plane_binding_one_end_leaves_the_other_free():
    start, goal = np.array([0.0, 0.0]), np.array([3.0, 0.0])
    qp = PathQP(start, goal, 2, 1.0, 0.0, 0.0, [-10, -10], [10, 10])
    hp = halfplanes([1], [[0.0, 1.0]], [0.5])
    one = HalfPlanes(hp.segment, hp.piece, hp.normal, hp.offset, hp.distance,
                     hp.penetrating, np.array([1]))  # point 1 only
    ref = np.array([[1.0, 1.0], [2.0, 1.0]])
    sol = qp.solve(ref, one, 10.0)
    assert sol.ok
    assert sol.x[0, 1] == pytest.approx(0.5, abs=1e-4)
    assert sol.x[1, 1] < 0.4  # not bound: pulled down towards the straight line
    both = qp.solve(ref, hp, 10.0)
    assert both.x[1, 1] == pytest.approx(0.5, abs=1e-4)


def test_osqp_prints_nothing_with_or_without_active_constraints(capfd):
    """OSQP prints 'Polishing not needed' (verbose off) when it polishes with no active row."""
    start, goal = np.array([0.0, 0.0]), np.array([3.0, 0.0])
    qp = PathQP(start, goal, 3, 1.0, 0.01, 0.0, [-10, -10], [10, 10],
                settings={'polishing': True})
    ref = np.array([[1.0, 0.5], [2.0, 0.5], [2.5, 0.2]])
    assert qp.solve(ref, NONE, 10.0).ok                              # no half-plane
    far = halfplanes([1, 2], [[0.0, 1.0], [0.0, 1.0]], [-5.0, -5.0])
    assert qp.solve(ref, far, 10.0).ok                               # none active
    near = halfplanes([1], [[0.0, 1.0]], [0.4])
    assert qp.solve(ref, near, 10.0).ok                              # active
    assert qp.solve(ref, near, 10.0, soft_above=-np.inf).usable      # every point soft
    out, _ = capfd.readouterr()  # Python's sys.stdout (where OSQP prints) and fd 1
    assert out == ''


def test_an_approximate_hard_answer_is_usable_only_after_a_real_effort(monkeypatch):
    """Large scenes: ADMM may stop at its limit; after 1000+ iterations the answer is kept."""
    import types
    start, goal = np.array([0.0, 0.0]), np.array([3.0, 0.0])
    ref = np.array([[1.0, 0.6], [2.0, 0.6]])
    hp = halfplanes([0, 1, 2], [[0.0, 1.0], [0.1, 1.0], [0.0, 1.0]], [0.5, 0.45, 0.5])
    for iterations, usable in ((5, False), (4000, True)):
        qp = PathQP(start, goal, 2, 1.0, 0.01, 0.0, [-10, -10], [10, 10])
        info = types.SimpleNamespace(status='maximum iterations reached', iter=iterations,
                                     status_val=osqp.SolverStatus.OSQP_MAX_ITER_REACHED)
        answer = types.SimpleNamespace(x=np.array([1.0, 0.5, 2.0, 0.5, 0.0]), y=np.zeros(qp._m),
                                       info=info)   # a hard step: one slack
        monkeypatch.setattr(osqp.OSQP, 'solve', lambda self, raise_error=False: answer)
        sol = qp.solve(ref, hp, 10.0)
        assert not sol.ok and sol.usable is usable
        np.testing.assert_allclose(sol.x, [[1.0, 0.5], [2.0, 0.5]])


def test_direct_setup_solves_like_the_public_osqpsetup():
    import scipy.sparse as sp
    from cfs_planner.core.osqp_backend import setup
    P = sp.triu(sp.csc_matrix(np.array([[4.0, 1.0], [1.0, 2.0]])), format='csc')
    q = np.array([1.0, 1.0])
    A = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]))
    lower = np.array([1.0, 0.0, -np.inf])
    upper = np.array([1.0, 0.7, 0.7])
    settings = {'verbose': False, 'eps_abs': 1e-9, 'eps_rel': 1e-9, 'polishing': True}
    direct = setup(P, q, A, lower, upper, settings)
    assert not direct._derivative_cache   # the extension's solver made directly
    assert direct.settings.eps_abs == 1e-9 and direct.settings.polishing
    public = osqp.OSQP()
    public.setup(P, q, A, lower, upper, **settings)
    a, b = direct.solve(raise_error=False), public.solve(raise_error=False)
    assert a.info.status_val == b.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    np.testing.assert_allclose(a.x, [0.3, 0.7], atol=1e-7)
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)
    # A setting the extension does not know takes the public way (which rejects it).
    with pytest.raises(ValueError):
        setup(P, q, A, lower, upper, {'no_such_setting': 1})
    # A step size set up directly is the one the public way gives: the same iterations,
    # which (with a fixed step) differ from one step size to another.
    iterations = set()
    for rho in (0.1, 1.0, 5.0):
        fixed = dict(settings, rho=rho, adaptive_rho=False)
        direct = setup(P, q, A, lower, upper, fixed)
        assert not direct._derivative_cache and direct.settings.rho == rho
        public = osqp.OSQP()
        public.setup(P, q, A, lower, upper, **fixed)
        a, b = direct.solve(raise_error=False), public.solve(raise_error=False)
        assert a.info.iter == b.info.iter
        np.testing.assert_allclose(a.x, b.x, atol=1e-12)
        iterations.add(a.info.iter)
    assert len(iterations) == 3
    # Settings are applied: one ADMM iteration cannot solve it.
    capped = setup(P, q, A, lower, upper, {'verbose': False, 'max_iter': 1,
                                           'polishing': False})
    res = capped.solve(raise_error=False)
    assert res.info.status_val == osqp.SolverStatus.OSQP_MAX_ITER_REACHED


@pytest.mark.parametrize('capacity', [[1], [1, 3, 2], [4, 1, 1, 5], [0, 2, 7, 1, 3]])
def test_the_row_layout_is_the_one_its_docstring_describes(capacity):
    """Boxes first, each point's half-plane rows in order, then the slack bounds."""
    from cfs_planner.core.qp_rows import rows_for
    n = len(capacity)
    rows = rows_for(n, capacity)
    cap = [max(c, 1) for c in capacity]
    slots = 2 * n + sum(cap)
    expected = np.zeros((slots + n, 3 * n))
    row = 2 * n
    for i, c in enumerate(cap):
        expected[2 * i, 2 * i] = expected[2 * i + 1, 2 * i + 1] = 1.0      # its box
        assert rows.first_row[i] == row
        expected[row:row + c, [2 * i, 2 * i + 1]] = 2.0                  # a normal's place
        expected[row:row + c, 2 * n + i] = 1.0                           # its slack
        expected[slots + i, 2 * n + i] = 1.0                             # the slack's bound
        row += c
    assert rows.hard_rows == slots + 1 and rows.rows == slots + n
    # OSQP reads the columns as they are: each one's rows strictly increasing.
    for col in range(3 * n):
        assert np.all(np.diff(rows.indices[rows.indptr[col]:rows.indptr[col + 1]]) > 0)
    pattern = rows.matrix(np.ones_like(rows.data), True)
    assert pattern.nnz == np.count_nonzero(expected)
    np.testing.assert_array_equal(pattern.toarray(), expected != 0)
    # The stored values: ones for the boxes and slacks, zeros where the normals go ...
    np.testing.assert_array_equal(rows.matrix(rows.data, True).toarray(),
                                  np.where(expected == 1.0, 1.0, 0.0))
    # ... which xptr / yptr point at, a point's r-th row at xptr[i] + r (and yptr[i] + r).
    for i, c in enumerate(cap):
        for r in range(c):
            for col, ptr in ((2 * i, rows.xptr), (2 * i + 1, rows.yptr)):
                assert rows.indptr[col] <= ptr[i] + r < rows.indptr[col + 1]
                assert rows.indices[ptr[i] + r] == rows.first_row[i] + r


@pytest.mark.parametrize('n', [1, 2, 3, 8, 50])
@pytest.mark.parametrize('capacity', [0, 1, 2, 3, 7])
def test_one_capacity_for_all_points_lays_out_the_rows_of_the_general_form(n, capacity):
    """A new problem's layout (one int) against the same capacity given per point."""
    from cfs_planner.core.qp_rows import rows_for
    one = rows_for(n, capacity)
    general = rows_for(n, np.full(n, capacity))
    for name in ('capacity', 'first_row', 'indptr', 'indices', 'xptr', 'yptr', 'data'):
        a, b = getattr(one, name), getattr(general, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    for name in ('n', 'hard_rows', 'rows', 'hard_entries'):
        assert getattr(one, name) == getattr(general, name), name


def test_the_hard_form_is_the_soft_form_with_its_slacks_at_zero():
    """A step without slacks gives the answer of the soft form with every slack fixed."""
    from cfs_planner.core.qp_rows import rows_for
    rows = rows_for(3, [1, 3, 2])
    soft = rows.matrix(rows.data, True).toarray()
    hard = rows.matrix(rows.data, False).toarray()
    # The hard form: the points' columns and the first slack's, the rows before the
    # other slacks' bounds.
    np.testing.assert_array_equal(hard, soft[:rows.hard_rows, :2 * 3 + 1])
    assert rows.hard_rows == 2 * 3 + 6 + 1 and rows.rows == 2 * 3 + 6 + 3
    start, goal = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    ref = np.array([[1.0, 1.5], [2.0, 1.5], [3.0, 1.5]])
    hp = halfplanes([1, 2], [[0.0, 1.0], [0.1, 1.0]], [1.0, 1.2])
    violated = halfplanes([1], [[0.0, 1.0]], [2.0])
    hard_only = PathQP(start, goal, 3, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    first = hard_only.solve(ref, hp, 10.0)
    assert first.ok and not first.soft and hard_only._solvers[True] is None
    switched = PathQP(start, goal, 3, 1.0, 0.1, 0.0, [-10, -10], [10, 10])
    assert switched.solve(ref, violated, 10.0).soft          # the soft form from here on
    second = switched.solve(ref, hp, 10.0)
    assert second.ok and not second.soft and switched._solvers[True] is not None
    np.testing.assert_allclose(first.x, second.x, atol=1e-6)
    assert np.all(switched.slack < 1e-9) and np.all(hard_only.slack == 0.0)
    for x in (first.x, second.x):
        assert x[0, 1] >= 1.0 - 1e-6 and x[1, 1] >= 1.0 - 1e-6
        assert 0.1 * x[1, 0] + x[1, 1] >= 1.2 - 1e-6 and 0.1 * x[2, 0] + x[2, 1] >= 1.2 - 1e-6
    # A new plan on the pooled problem starts in the hard form again.
    switched.set_ends(start, goal)
    third = switched.solve(ref, hp, 10.0)
    np.testing.assert_allclose(third.x, first.x, atol=1e-6)
    # soft_form keeps every step in the soft form, with the same answer.
    full = PathQP(start, goal, 3, 1.0, 0.1, 0.0, [-10, -10], [10, 10], soft_form=True)
    for _ in range(2):
        step = full.solve(ref, hp, 10.0)
        assert step.ok and full._solvers[True] is not None and full._last[0]   # soft
        np.testing.assert_allclose(step.x, first.x, atol=1e-6)
        full.set_ends(start, goal)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 12), st.booleans(), st.integers(0, 2**31 - 1))
def test_move_limits_are_the_reference_clipped_bit_for_bit(n, per_point, seed):
    # np.clip's numbers, signed zeros and NaN included (the limits are written without it).
    rng = np.random.default_rng(seed)
    lower, upper = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    qp = PathQP(np.zeros(2), np.ones(2), n, 1.0, 0.1, 0.0, lower, upper)
    ref = rng.choice([-2.0, -1.0, -0.0, 0.0, 0.3, 1.0, 2.5, np.nan], size=(n, 2))
    ref += rng.normal(0.0, 0.5, size=(n, 2)) * rng.integers(0, 2, size=(n, 2))
    delta = rng.choice([0.0, 0.25, 1.0], size=n) if per_point else 0.5
    lo, hi = qp.move_limits(ref, delta)
    d = np.asarray(delta)[:, None] if per_point else delta
    for got, want in ((lo, np.clip(ref - d, lower, upper)), (hi, np.clip(ref + d, lower, upper))):
        assert got.shape == (n, 2)
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 9), st.floats(0.1, 3.0), st.floats(0.0, 2.0), st.floats(0.0, 2.0),
       st.integers(0, 2**31 - 1))
def test_hessian_values_are_twice_the_bands_they_come_from(n, a, b, c, seed):
    from cfs_planner.core.objective import hessian_values, quadratic_bands, upper_hessian
    rng = np.random.default_rng(seed)
    bands = quadratic_bands(n, a, b, c, rng.uniform(0.05, 20.0, size=n + 1))
    # Q per coordinate from the bands, spread over the interleaved points: P = 2 Q.
    q = np.zeros((n, n))
    for i in range(n):
        for o in range(3):
            if i + o < n:
                q[i, i + o] = q[i + o, i] = bands[o, i + 1]
    full = np.kron(q, np.eye(2))
    np.testing.assert_array_equal(upper_hessian(bands).toarray(), np.triu(2.0 * full))
    assert hessian_values(bands).tolist() == upper_hessian(bands).data.tolist()


def test_the_direct_solve_reads_what_the_public_solve_gives():
    from cfs_planner.core.osqp_backend import setup, solve_once
    import scipy.sparse as sp
    P = sp.triu(sp.csc_matrix(np.array([[4.0, 1.0], [1.0, 2.0]])), format='csc')
    q = np.array([1.0, 1.0])
    A = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]))
    lower, upper = np.array([1.0, 0.0, -np.inf]), np.array([1.0, 0.7, 0.7])
    settings = {'verbose': False, 'eps_abs': 1e-9, 'eps_rel': 1e-9, 'polishing': True}
    for capped in (False, True):        # solved, and stopped at its iteration limit
        extra = {'max_iter': 1, 'polishing': False} if capped else {}
        direct, public = (setup(P, q, A, lower, upper, dict(settings, **extra))
                          for _ in range(2))
        status_val, status, iterations, x, y = solve_once(direct)
        res = public.solve(raise_error=False)
        assert (status_val, status, iterations) == (
            res.info.status_val, res.info.status, res.info.iter)
        assert status_val == (osqp.SolverStatus.OSQP_MAX_ITER_REACHED if capped
                              else osqp.SolverStatus.OSQP_SOLVED)
        assert x.tolist() == res.x.tolist() and y.tolist() == res.y.tolist()
    # A solve method replaced (as the tests replace it to make OSQP fail) is the one called.
    replaced = type('Replaced', (osqp.OSQP,), {'solve': lambda self, raise_error=None: res})
    other = replaced(algebra='builtin')
    assert solve_once(other)[3] is res.x


def test_a_step_meets_the_stated_tolerance_on_the_kkt_conditions(monkeypatch):
    """Each answer is optimal to the planner's eps 1e-5 (OSQP's own residuals, recomputed)."""
    import scipy.sparse as sp
    from cfs_planner.core import qp as qp_module
    patterns, seen = {}, {}
    real_setup, real_update = qp_module.setup, qp_module.update

    def record_setup(P, q, A, lower, upper, settings):
        solver = real_setup(P, q, A, lower, upper, settings)
        patterns[id(solver)] = (P.tocsc(), A.tocsc())
        seen.update(P=patterns[id(solver)][0], A=patterns[id(solver)][1], q=q.copy(),
                    l=lower.copy(), u=upper.copy())
        return solver

    def record_update(solver, q, lower, upper, ax, px=None, finite=False):
        P, A = (m.copy() for m in patterns[id(solver)])
        A.data = np.array(ax, dtype=float)
        if px is not None:
            P.data = np.array(px, dtype=float)
            patterns[id(solver)] = (P, patterns[id(solver)][1])   # P's values stay
        seen.update(P=P, A=A, q=q.copy(), l=lower.copy(), u=upper.copy())
        return real_update(solver, q, lower, upper, ax, px, finite)

    monkeypatch.setattr(qp_module, 'setup', record_setup)
    monkeypatch.setattr(qp_module, 'update', record_update)
    rng = np.random.default_rng(3)
    n, forms = 12, set()
    for plan in range(4):
        problem = PathQP(np.zeros(2), np.array([13.0, 0.0]), n, 1.0, 0.05, 0.1, [-5, -5],
                         [20, 20])
        assert (problem.settings['eps_abs'], problem.settings['eps_rel']) == (1e-5, 1e-5)
        for step in range(3):
            ref = np.column_stack([np.arange(1.0, n + 1), 1.0 + 0.3 * rng.random(n)])
            # Tilted floors near the reference's segments: some met, some violated.
            segments = rng.choice(n + 1, size=5, replace=False)
            tilt = rng.uniform(-0.5, 0.5, 5)
            normals = np.column_stack([np.sin(tilt), np.cos(tilt)])
            near = ref[np.clip(segments - 1, 0, n - 1)]
            offsets = np.einsum('kd,kd->k', normals, near) - 0.3 * (plan % 2)
            sol = problem.solve(ref, halfplanes(segments, normals, offsets), 1.5)
            assert sol.ok
            forms.add(sol.soft)
            form, z, y = problem._last
            P, A, q, lo, hi = (seen[k] for k in 'PAqlu')
            assert A.shape == (y.shape[0], z.shape[0])
            ax = A @ z
            proj = np.clip(ax, lo, hi)
            eps = 1e-5
            prim = np.abs(ax - proj).max()
            assert prim <= eps + eps * max(np.abs(ax).max(), np.abs(proj).max())
            px, aty = (P + sp.triu(P, 1).T) @ z, A.T @ y
            dual = np.abs(px + q + aty).max()
            assert dual <= eps + eps * max(np.abs(px).max(), np.abs(aty).max(),
                                           np.abs(q).max())
            # A multiplier pushes only on a bound its row meets, from the right side.
            big = 1e-6 * max(1.0, np.abs(y).max())
            gap = 1e-4 * max(1.0, np.abs(ax).max())
            assert np.all((y > big) <= (hi - ax <= gap))
            assert np.all((y < -big) <= (ax - lo <= gap))
    assert forms == {False, True}       # hard steps and soft ones


def test_osqp_runs_with_the_settings_the_planner_states():
    """Step size 1, a fixed adaptive-rho interval, termination checked every 25 iterations."""
    start, goal = np.zeros(2), np.array([8.0, 0.0])
    ref = np.column_stack([np.arange(1.0, 8.0), np.full(7, 0.4)])
    problem = PathQP(start, goal, 7, 1.0, 0.05, 0.1, [-9, -9], [9, 9])
    hp = halfplanes([2, 3, 4], [[0.0, 1.0], [0.02, 1.0], [-0.02, 1.0]], [0.2, 0.2, 0.2])
    iterations = []
    for shift in (0.0, 0.05, 0.1):
        sol = problem.solve(ref + [0.0, shift], hp, 1.0)
        assert sol.ok and not sol.soft
        iterations.append(sol.iterations)
    # The C solver's own settings (osqp 1.1.3 keeps its default interval of 50: the
    # interval is tied to check_termination only when set to 0).
    own = problem._solver._solver.get_settings()
    assert own.rho == 1.0 and own.check_termination == 25
    assert own.adaptive_rho and own.adaptive_rho_interval == 50
    assert own.eps_abs == own.eps_rel == 1e-5
    assert own.polishing and own.warm_starting and own.scaling == 0
    # ADMM stops only where it checks.
    assert all(k % 25 == 0 for k in iterations)


@pytest.mark.parametrize('n', [4, 5, 9])
def test_the_fixed_ends_linear_terms_are_the_bands_times_the_ends(n):
    """The ends' terms 2 Q[i, 0] start + 2 Q[i, N + 1] goal, from the bands as written."""
    rng = np.random.default_rng(n)
    start, goal = rng.normal(size=2), rng.normal(size=2)
    qp = PathQP(start, goal, n, 1.3, 0.2, 0.7, [-10, -10], [10, 10])
    qp.set_length_weights(rng.uniform(0.5, 2.0, n + 1))
    bands = qp._quadratic()
    expected = np.zeros((n, 2))
    for i in range(1, n + 1):                       # path index of interior point i - 1
        to_start = bands[i, 0] if i <= 2 else 0.0    # Q[i, 0] = bands[i, 0]
        to_goal = bands[n + 1 - i, i] if n + 1 - i <= 2 else 0.0
        expected[i - 1] = 2.0 * (to_start * start + to_goal * goal)
    np.testing.assert_array_equal(qp._end_terms(), expected)
