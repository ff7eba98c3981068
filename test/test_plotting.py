"""Pictures: what is drawn (pieces, circles, radius band, paths) and that files are written."""
import pathlib
import struct

from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.obstacle_model import assemble, build_obstacle_model
from cfs_planner.core.result import PlanResult, Status
from cfs_planner.core.scene import make_obstacle, Obstacle, Scene
from cfs_planner.core.scene_file import load_scene
from cfs_planner.plotting import Panel, plot_plan, plot_plans
from matplotlib.patches import Circle, PathPatch
import numpy as np
import pytest
from shapely.geometry import Polygon

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENES = ROOT / 'config' / 'scenes'
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'

# A collision-free path over the seed's obstacles (over o1's top, then above o3 and o4).
SEED_PATH = np.array([[0, 0], [3, 4], [4, 4], [8, 2], [10, 0]], dtype=float)


def seed_result(path=SEED_PATH, **changes):
    length = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
    fields = {'status': Status.OK, 'path': path, 'length': length, 'iterations': 4,
              'costs': [3.0, 2.0, 1.5, 1.4], 'time_s': 0.0021, 'reason': 'Planned.',
              'converged': True, 'initial_path': np.linspace([0, 0], [10, 0], 12)}
    fields.update(changes)
    return PlanResult(**fields)


def png_size(path):
    data = pathlib.Path(path).read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    return struct.unpack('>II', data[16:24])


def labels(fig):
    return [text.get_text() for text in fig.axes[0].get_legend().get_texts()]


def test_plot_plan_writes_png_with_pieces_reference_and_path(tmp_path):
    scene = load_scene(SCENES / 'seed.yaml')
    model = build_obstacle_model(scene, PlannerConfig())
    out = tmp_path / 'seed.png'
    fig = plot_plan(scene, seed_result(), model=model, out_path=out, dpi=50)
    width, height = png_size(out)
    assert (width, height) == tuple(round(v * 50) for v in fig.get_size_inches())
    assert out.stat().st_size > 5000
    names = labels(fig)
    assert f'{model.num_pieces} convex pieces' in names
    assert 'initial reference' in names and 'path (5 points)' in names
    assert {'bounds', 'obstacles', 'start', 'goal'} <= set(names)
    title = fig.axes[0].get_title()
    assert 'seed: ok' in title and 'length 13.' in title and '4 iterations' in title
    assert '2.1 ms' in title
    # The drawn lines are the reference and the path, point for point.
    lines = {line.get_label(): line.get_xydata() for line in fig.axes[0].get_lines()}
    np.testing.assert_allclose(lines['path (5 points)'], SEED_PATH)
    np.testing.assert_allclose(lines['initial reference'][[0, -1]], [[0, 0], [10, 0]])


def test_circle_model_draws_one_disc_per_circle():
    scene = load_scene(SCENES / 'seed.yaml')
    centres = [np.array([[3.5, 2.0]]), np.array([[5.5, 1.5]]), np.array([[7.5, 1.5]])]
    model = assemble('circle', centres, [2.2, 0.71, 0.71], [1, 3, 4])
    fig = plot_plan(scene, seed_result(), model=model)
    discs = [p for p in fig.axes[0].patches if isinstance(p, Circle)]
    assert sorted(round(d.get_radius(), 2) for d in discs) == [0.71, 0.71, 2.2]
    assert '3 enclosing circles' in labels(fig)


def test_robot_radius_band_and_grown_obstacles():
    scene = load_scene(SCENES / 'disc_robot.yaml')
    path = np.array([[1, 1], [2.5, 5.5], [4.5, 5.5], [5.5, 2.4], [9, 1]], dtype=float)
    fig = plot_plan(scene, seed_result(path=path), config=PlannerConfig())
    names = labels(fig)
    assert 'robot (radius 0.4 m)' in names
    assert 'obstacles and bounds grown by 0.4 m' in names
    # The band is the path buffered by the radius: it contains a point 0.39 m off the path.
    band = [p for p in fig.axes[0].patches if isinstance(p, PathPatch)
            and 0 < p.get_facecolor()[3] < 0.5 and p.get_path().contains_point((1.0, 1.39))]
    assert band


def test_failed_plan_shows_status_and_reason_and_no_path():
    scene = load_scene(SCENES / 'u_trap.yaml')
    result = PlanResult(Status.NO_PATH, reason='Start and goal lie in different free regions.',
                        time_s=0.001)
    fig = plot_plan(scene, result, config=PlannerConfig(obstacle_model='polygon'))
    title = fig.axes[0].get_title()
    assert 'u_trap: no_path' in title and 'different free regions' in title
    assert 'length' not in title
    assert not [n for n in labels(fig) if n.startswith('path')]


def test_scene_only_and_custom_title():
    scene = load_scene(SCENES / 'nonconvex.yaml')
    fig = plot_plan(scene, None, title='just the scene')
    assert fig.axes[0].get_title() == 'just the scene'
    assert [n for n in labels(fig) if n.endswith('convex pieces')]


def test_plot_plans_draws_a_grid_of_panels(tmp_path):
    seed = load_scene(SCENES / 'seed.yaml')
    trap = load_scene(SCENES / 'u_trap.yaml')
    out = tmp_path / 'all.png'
    fig = plot_plans([(seed, seed_result()), Panel(trap, None, title='trap'),
                      {'scene': seed, 'result': None, 'title': 'seed again'},
                      (seed, seed_result(), None, 'fourth')],
                     out_path=out, columns=2, title='four panels', dpi=40)
    assert len(fig.axes) == 4
    assert [ax.get_title() for ax in fig.axes][1:] == ['trap', 'seed again', 'fourth']
    assert png_size(out)[0] > png_size(out)[1] * 0.5 and out.stat().st_size > 5000
    with pytest.raises(ValueError, match='no panels'):
        plot_plans([])


def test_missing_directory_is_an_error(tmp_path):
    scene = load_scene(SCENES / 'seed.yaml')
    with pytest.raises(OSError, match='does not exist'):
        plot_plan(scene, seed_result(), out_path=tmp_path / 'no' / 'x.png')


def test_repaired_and_holed_obstacles_are_drawn_as_they_are():
    base = load_scene(SCENES / 'seed.yaml')
    bowtie = make_obstacle(1, [[2, 2], [4, 4], [4, 2], [2, 4]], repair=True)
    ring = Obstacle(2, Polygon([(6, 1), (9, 1), (9, 4), (6, 4)],
                               [[(7, 2), (8, 2), (8, 3), (7, 3)]]))  # hole CCW like the shell
    scene = Scene(base.bounds, (0, 0), (10, 0), (bowtie, ring))
    fig = plot_plan(scene, None, dpi=60)
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())
    ax = fig.axes[0]

    def is_white(x, y):
        px, py = ax.transData.transform((x, y))
        return bool(np.all(image[int(round(image.shape[0] - py)), int(round(px)), :3] > 245))

    assert not is_white(2.3, 3.0) and not is_white(3.7, 3.0)   # the bow tie's two triangles
    assert is_white(3.0, 2.3)                                   # between them
    assert not is_white(6.5, 2.5)                               # the ring
    assert is_white(7.5, 2.5)                                   # its hole


def test_a_map_is_drawn_under_the_obstacles_the_right_way_up(tmp_path):
    from cfs_planner.core.maps.grid import GridMap
    from cfs_planner.plotting import grid_image, UNKNOWN_RGB
    # Row 0 (lowest y) holds an occupied and an unknown cell; row 1 is free.
    grid = GridMap(np.array([[100, -1, 0], [0, 0, 50]], dtype=np.int8), 1.0, (2.0, 1.0))
    rgb = grid_image(grid)
    assert rgb[0, 0].tolist() == [0, 0, 0] and rgb[0, 1].tolist() == list(UNKNOWN_RGB)
    assert rgb[1, 0].tolist() == [255, 255, 255] and 120 <= rgb[1, 2, 0] <= 135
    scene = Scene(grid.extent, (4.5, 2.5), (2.5, 2.5), (), 0.0)
    out = tmp_path / 'map.png'
    fig = plot_plan(scene, None, grid=grid, out_path=out, dpi=40)
    images = fig.axes[0].get_images()
    assert len(images) == 1
    image = images[0]
    assert image.origin == 'lower'   # image row 0 drawn at the bottom: the lowest y
    assert list(image.get_extent()) == [2.0, 5.0, 1.0, 3.0]
    np.testing.assert_array_equal(image.get_array(), rgb)
    assert 'map 3 x 2 cells of 1 m' in labels(fig)
    assert png_size(out)[0] > 100


def test_a_dense_path_is_drawn_as_a_line_without_a_marker_per_point():
    scene = load_scene(SCENES / 'seed.yaml')
    dense = np.linspace([0.0, 0.0], [10.0, 0.0], 400)
    fig = plot_plan(scene, seed_result(path=dense))
    line = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == 'path (400 points)'][0]
    assert line.get_marker() in (None, 'None', '')
    sparse = plot_plan(scene, seed_result())
    line = [ln for ln in sparse.axes[0].get_lines() if ln.get_label() == 'path (5 points)'][0]
    assert line.get_marker() == 'o'
