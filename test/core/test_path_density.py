"""Path density: points added after the CFS loop, never in it, and nothing else changed."""
import pathlib

from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.path_density import densify
from cfs_planner.core.planner import plan
from cfs_planner.core.scene_file import load_scene
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def segment_lengths(path):
    return np.hypot(*np.diff(path, axis=0).T)


def test_densify_keeps_the_points_and_splits_segments_evenly():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.25], [4.0, 4.25]])
    dense = densify(path, 0.3)
    # 1 m -> 4 pieces of 0.25; 0.25 m stays; 5 m -> 17 pieces.
    assert len(dense) == 1 + 4 + 1 + 17
    assert np.all(segment_lengths(dense) <= 0.3 + 1e-12)
    kept = [0, 4, 5, 22]
    assert np.array_equal(dense[kept], path)
    assert np.allclose(segment_lengths(dense[0:5]), 0.25)
    assert np.allclose(segment_lengths(dense[5:]), 5.0 / 17)
    # Every added point lies on its segment: collinear, between the ends.
    assert np.allclose(dense[5:, 1] - 0.25, (dense[5:, 0] - 1.0) * 4.0 / 3.0)
    assert segment_lengths(dense).sum() == pytest.approx(segment_lengths(path).sum())


def test_densify_exact_multiples_add_no_extra_point():
    dense = densify(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.1)
    assert len(dense) == 11


@pytest.mark.parametrize('spacing', [None, 0, 0.0])
def test_densify_off(spacing):
    path = np.array([[0.0, 0.0], [5.0, 0.0]])
    assert np.array_equal(densify(path, spacing), path)


@pytest.mark.parametrize('spacing', [-0.1, float('nan'), float('inf')])
def test_densify_refuses_bad_spacing(spacing):
    with pytest.raises(ValueError, match='path_resolution'):
        densify(np.array([[0.0, 0.0], [5.0, 0.0]]), spacing)


def test_densify_widens_the_spacing_rather_than_exceed_the_point_budget():
    dense = densify(np.array([[0.0, 0.0], [1000.0, 0.0]]), 1e-3, max_points=500)
    assert 400 <= len(dense) <= 500
    assert dense[0, 0] == 0.0 and dense[-1, 0] == 1000.0


@pytest.mark.parametrize('value', [-0.05, 1e-4, True, 'fine', float('nan')])
def test_config_refuses_bad_path_resolution(value):
    with pytest.raises(ValueError, match='path_resolution'):
        PlannerConfig(path_resolution=value).validate()


def test_plan_output_is_dense_but_the_loop_is_the_same():
    scene = load_scene(ROOT / 'config' / 'scenes' / 'seed.yaml')
    sparse = plan(scene, PlannerConfig())
    dense = plan(scene, PlannerConfig(path_resolution=0.05))
    assert sparse.ok and dense.ok
    assert len(sparse.path) == PlannerConfig().num_waypoints + 2
    assert np.all(segment_lengths(dense.path) <= 0.05 + 1e-9)
    # The same iterations on the same waypoints: the dense points never entered the QP.
    assert dense.iterations == sparse.iterations
    assert np.array_equal(dense.initial_path, sparse.initial_path)
    assert dense.length == pytest.approx(sparse.length, rel=1e-12)
    # The planned waypoints are all in the dense path, in order.
    index = [int(np.argmin(np.hypot(*(dense.path - p).T))) for p in sparse.path]
    assert index == sorted(index)
    assert np.allclose(dense.path[index], sparse.path, atol=1e-12)


def test_drop_collinear_undoes_densify_and_keeps_real_corners():
    from cfs_planner.core.path_density import drop_collinear
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.25], [4.0, 4.25], [4.0, 4.0]])
    assert np.array_equal(drop_collinear(densify(path, 0.07)), path)
    # A point on the line but beyond its neighbours (a turn back) is a corner: kept.
    back = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.0]])
    assert np.array_equal(drop_collinear(back), back)
    assert np.array_equal(drop_collinear(path[:2]), path[:2])


def test_a_dense_warm_start_warm_starts_as_its_corners_do():
    scene = load_scene(ROOT / 'config' / 'scenes' / 'seed.yaml')
    # The straight initialisation keeps a usable warm start without asking the search.
    dense_config = PlannerConfig(path_resolution=0.02, initialization='straight')
    first = plan(scene, PlannerConfig(path_resolution=0.02))
    assert first.ok and len(first.path) > 500
    moved = scene.replace(start=(0.2, 0.1))
    from cfs_planner.core.path_density import drop_collinear
    from_dense = plan(moved, dense_config, warm_start=first.path)
    from_corners = plan(moved, dense_config, warm_start=drop_collinear(first.path))
    assert from_dense.ok and from_corners.ok
    assert 'warm start' in from_dense.reason
    assert np.array_equal(from_dense.initial_path, from_corners.initial_path)
    assert len(from_dense.initial_path) == dense_config.num_waypoints + 2
    assert np.array_equal(from_dense.path, from_corners.path)
