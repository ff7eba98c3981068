"""
The benchmark's scenes: the shipped ones plus a generated suite with a fixed seed.

Every generated scene is labelled with its kind and whether a path exists; the label is
checked on the exact geometry (free space = bounds minus the obstacles grown by the robot
radius) rather than trusted, so a generator that happened to close every gap is redrawn.
"""
from dataclasses import dataclass
import glob
import math
import os
from typing import Callable, List, Optional, Sequence

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
import numpy as np
from shapely.geometry import Point, Polygon

# The kinds of the generated suite, in table order. Feasible unless named infeasible.
KINDS = ('sparse', 'dense', 'walls', 'utrap', 'maze', 'touching', 'infeasible_goal',
         'infeasible_start', 'large100', 'large200')
INFEASIBLE_KINDS = ('infeasible_goal', 'infeasible_start')
# The --quick subset: one scene of each of these kinds and the seed's own scene.
QUICK_KINDS = ('sparse', 'dense', 'utrap', 'maze', 'touching', 'infeasible_goal',
               'infeasible_start', 'large100')
QUICK_SHIPPED = ('seed',)
DEFAULT_SEED = 20260512


@dataclass(frozen=True)
class BenchScene:
    """One benchmark case: a scene, its kind and whether a collision-free path exists."""

    name: str
    kind: str
    scene: Scene
    feasible: bool


def free_space(scene: Scene):
    """
    Return the region the robot centre may occupy, as the exact check defines it.

    Bounds shrunk by the robot radius, minus the obstacles grown by it.
    """
    return CollisionChecker(scene).free_space()


def free_component(scene: Scene) -> Optional[Polygon]:
    """Return the connected part of the free space that holds the start, or None."""
    free = free_space(scene)
    start = Point(scene.start)
    for part in getattr(free, 'geoms', [free]):
        if isinstance(part, Polygon) and part.covers(start):
            return part
    return None


def path_exists(scene: Scene) -> bool:
    """Tell whether start and goal are free and in one connected part of the free space."""
    checker = CollisionChecker(scene)
    if not (checker.point_is_free(scene.start) and checker.point_is_free(scene.goal)):
        return False
    part = free_component(scene)
    return part is not None and part.covers(Point(scene.goal))


# --- shapes -----------------------------------------------------------------------------

def _convex(rng, center, size) -> np.ndarray:
    """Draw a random convex polygon about ``size`` across (hull of random points)."""
    k = rng.integers(5, 9)
    pts = center + rng.uniform(-size / 2, size / 2, size=(k, 2))
    hull = np.asarray(Polygon(pts).convex_hull.exterior.coords)[:-1]
    if len(hull) < 3:
        return _box(center, size, size)
    return hull


def _star(rng, center, size) -> np.ndarray:
    """Draw a random star-shaped (generally non-convex) simple polygon."""
    k = rng.integers(6, 11)
    angles = np.sort(rng.uniform(0, 2 * math.pi, size=k))
    angles += np.linspace(0, 0.2, k)          # keep them distinct
    radii = rng.uniform(0.25, 0.5, size=k) * size
    return center + np.c_[radii * np.cos(angles), radii * np.sin(angles)]


def _ell(rng, center, size) -> np.ndarray:
    """Draw an L-shaped polygon, randomly rotated."""
    s, t = size / 2, size / 6
    pts = np.array([[-s, -s], [s, -s], [s, -s + 2 * t], [-s + 2 * t, -s + 2 * t],
                    [-s + 2 * t, s], [-s, s]])
    return center + _rotate(pts, rng.uniform(0, 2 * math.pi))


def _box(center, w, h, angle=0.0) -> np.ndarray:
    pts = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    return np.asarray(center) + _rotate(pts, angle)


def _rotate(pts, angle) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(pts) @ np.array([[c, s], [-s, c]])


def _rect(x0, y0, x1, y1) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


# --- generators -------------------------------------------------------------------------

def _scatter(rng, bounds: Bounds, count, shapes, size_range, keep_clear: Sequence,
             clear_radius, overlap=False) -> List[np.ndarray]:
    """Place ``count`` random shapes inside the bounds, away from the given points."""
    placed, polys = [], []
    tries = 0
    while len(placed) < count and tries < 200 * count:
        tries += 1
        size = rng.uniform(*size_range)
        center = rng.uniform([bounds.min_x + size / 2, bounds.min_y + size / 2],
                             [bounds.max_x - size / 2, bounds.max_y - size / 2])
        shape = shapes[rng.integers(len(shapes))]
        pts = shape(rng, center, size)
        poly = Polygon(pts)
        if not poly.is_valid or poly.area <= 1e-3:
            continue
        if any(poly.distance(Point(p)) < clear_radius for p in keep_clear):
            continue
        if not overlap and any(poly.distance(q) < 0.05 for q in polys):
            continue
        placed.append(pts)
        polys.append(poly)
    return placed


def _make(name, bounds, start, goal, polygons, radius) -> Scene:
    obstacles = [make_obstacle(i + 1, np.round(p, 6).tolist()) for i, p in enumerate(polygons)]
    return Scene(bounds, tuple(start), tuple(goal), tuple(obstacles), robot_radius=radius,
                 name=name)


def _random_field(rng, name, count, radius, width=20.0, height=12.0, shapes=None,
                  size_range=(0.8, 2.5), overlap=False) -> Scene:
    bounds = Bounds(0.0, 0.0, width, height)
    start = (0.5 + radius, rng.uniform(1.0, height - 1.0))
    goal = (width - 0.5 - radius, rng.uniform(1.0, height - 1.0))
    shapes = shapes or (_convex,)
    polys = _scatter(rng, bounds, count, shapes, size_range, (start, goal), radius + 0.3,
                     overlap)
    return _make(name, bounds, start, goal, polys, radius)


def gen_sparse(rng, name, radius) -> Scene:
    """Generate a few convex obstacles with plenty of room."""
    return _random_field(rng, name, 8, radius)


def gen_dense(rng, name, radius) -> Scene:
    """Generate a dense field of convex, star- and L-shaped obstacles (they may overlap)."""
    return _random_field(rng, name, 30, radius, shapes=(_convex, _star, _ell),
                         size_range=(0.8, 2.2), overlap=True)


def gen_walls(rng, name, radius) -> Scene:
    """Long thin walls at random angles."""
    bounds = Bounds(0.0, 0.0, 20.0, 12.0)
    start, goal = (0.6 + radius, rng.uniform(2, 10)), (19.4 - radius, rng.uniform(2, 10))
    polys = []
    for _ in range(300):
        if len(polys) >= 8:
            break
        length, width = rng.uniform(4.0, 8.0), rng.uniform(0.1, 0.25)
        center = rng.uniform([3, 1.5], [17, 10.5])
        pts = _box(center, length, width, rng.uniform(0, math.pi))
        poly = Polygon(pts)
        if not bounds.polygon.contains(poly):
            continue
        if any(poly.distance(Point(p)) < radius + 0.5 for p in (start, goal)):
            continue
        if any(poly.distance(Polygon(q)) < 0.1 for q in polys):
            continue
        polys.append(pts)
    return _make(name, bounds, start, goal, polys, radius)


def gen_utrap(rng, name, radius) -> Scene:
    """Generate a U-shaped trap around the start, open away from the goal, and clutter."""
    bounds = Bounds(0.0, 0.0, 20.0, 12.0)
    start = (rng.uniform(5.0, 7.0), rng.uniform(5.0, 7.0))
    goal = (rng.uniform(16.0, 19.0), rng.uniform(2.0, 10.0))
    depth, half, t = rng.uniform(2.5, 3.5), rng.uniform(1.5, 2.2), 0.3
    # the U opens towards -x (away from the goal); start sits inside near its bottom
    x_back = start[0] + 1.0 + radius
    u = np.array([[x_back - depth, half], [x_back, half], [x_back, -half],
                  [x_back - depth, -half], [x_back - depth, -half + t], [x_back - t, -half + t],
                  [x_back - t, half - t], [x_back - depth, half - t]])
    u = np.c_[u[:, 0], u[:, 1] + start[1]]
    u = start + _rotate(u - start, rng.uniform(-0.3, 0.3))
    clutter = _scatter(rng, bounds, 6, (_convex,), (0.8, 1.8), (start, goal), radius + 0.3)
    upoly = Polygon(u)
    clutter = [c for c in clutter if Polygon(c).distance(upoly) > 2 * radius + 0.3]
    return _make(name, bounds, start, goal, [u] + clutter, radius)


def gen_maze(rng, name, radius) -> Scene:
    """Generate a zig-zag maze: walls hanging from the top and standing on the bottom."""
    width, height = 20.0, 10.0
    bounds = Bounds(0.0, 0.0, width, height)
    n = int(rng.integers(4, 7))
    gap = rng.uniform(1.4, 2.2) + 2 * radius
    t = 0.3
    xs = np.linspace(0, width, n + 2)[1:-1] + rng.uniform(-0.5, 0.5, size=n)
    polys = []
    for i, x in enumerate(xs):
        if i % 2 == 0:
            polys.append(_rect(x - t / 2, gap, x + t / 2, height))     # touches the top
        else:
            polys.append(_rect(x - t / 2, 0.0, x + t / 2, height - gap))  # touches the bottom
    start = (0.6 + radius, 0.6 + radius)
    goal = (width - 0.6 - radius, height / 2)
    return _make(name, bounds, start, goal, polys, radius)


def gen_touching(rng, name, radius) -> Scene:
    """Boxes touching each other and the boundary, leaving winding corridors."""
    width, height = 20.0, 12.0
    bounds = Bounds(0.0, 0.0, width, height)
    polys = []
    # columns of stacked boxes: each column touches the top or the bottom and is built
    # from boxes that share edges; a random gap leaves a corridor
    cols = np.linspace(3.0, 17.0, 5)
    for i, x in enumerate(cols):
        w = rng.uniform(0.8, 1.6)
        gap = rng.uniform(1.8, 2.6) + 2 * radius
        gap_lo = rng.uniform(0.0, height - gap)
        ys = [0.0]
        y = 0.0
        while y < gap_lo - 0.2:
            y = min(gap_lo, y + rng.uniform(1.2, 2.5))
            ys.append(y)
        for a, b in zip(ys[:-1], ys[1:]):
            if b - a > 0.2:
                polys.append(_rect(x - w / 2, a, x + w / 2, b))
        ys = [gap_lo + gap]
        y = ys[0]
        while y < height - 0.2:
            y = min(height, y + rng.uniform(1.2, 2.5))
            ys.append(y)
        for a, b in zip(ys[:-1], ys[1:]):
            if b - a > 0.2:
                polys.append(_rect(x - w / 2, a, x + w / 2, b))
        # a side box touching the column (shares part of an edge)
        if i % 2 == 0 and gap_lo > 2.0:
            polys.append(_rect(x + w / 2, 0.0, x + w / 2 + 0.8, rng.uniform(0.5, gap_lo - 0.2)))
    start = (0.6 + radius, rng.uniform(1.0, 11.0))
    goal = (19.4 - radius, rng.uniform(1.0, 11.0))
    return _make(name, bounds, start, goal, polys, radius)


def gen_infeasible_goal(rng, name, radius) -> Scene:
    """Generate a goal enclosed by four overlapping walls, plus clutter."""
    bounds = Bounds(0.0, 0.0, 20.0, 12.0)
    goal = (rng.uniform(13.0, 17.0), rng.uniform(4.0, 8.0))
    start = (1.0 + radius, rng.uniform(2.0, 10.0))
    s, t = rng.uniform(1.2, 2.0), 0.3
    gx, gy = goal
    ring = [_rect(gx - s, gy - s, gx + s, gy - s + t), _rect(gx - s, gy + s - t, gx + s, gy + s),
            _rect(gx - s, gy - s, gx - s + t, gy + s), _rect(gx + s - t, gy - s, gx + s, gy + s)]
    clutter = _scatter(rng, bounds, 6, (_convex, _star), (0.8, 1.8), (start,), radius + 0.3)
    box = Polygon(_rect(gx - s, gy - s, gx + s, gy + s)).buffer(0.3)
    clutter = [c for c in clutter if Polygon(c).distance(box) > 0.2]
    return _make(name, bounds, start, goal, ring + clutter, radius)


def gen_infeasible_start(rng, name, radius) -> Scene:
    """Generate a scene whose start lies inside an obstacle."""
    scene = _random_field(rng, name, 8, radius)
    blob = _convex(rng, np.asarray(scene.start) + [0.4, 0.0], 1.6)
    if not Polygon(blob).contains(Point(scene.start)):
        blob = _box(np.asarray(scene.start) + [0.2, 0.0], 1.2, 1.2)
    extra = make_obstacle(len(scene.obstacles) + 1, np.round(blob, 6).tolist())
    return scene.replace(obstacles=scene.obstacles + (extra,))


def gen_large(count) -> Callable:
    """Large scenes of ``count`` convex and non-convex obstacles."""
    def gen(rng, name, radius):
        side = math.sqrt(count / 0.2)     # about 0.2 obstacles per square metre
        return _random_field(rng, name, count, radius, width=side * 1.4, height=side / 1.4,
                             shapes=(_convex, _star, _ell), size_range=(0.6, 1.4))
    gen.__doc__ = f'A large scene of {count} obstacles.'
    return gen


GENERATORS = {
    'sparse': gen_sparse, 'dense': gen_dense, 'walls': gen_walls, 'utrap': gen_utrap,
    'maze': gen_maze, 'touching': gen_touching, 'infeasible_goal': gen_infeasible_goal,
    'infeasible_start': gen_infeasible_start, 'large100': gen_large(100),
    'large200': gen_large(200),
}
RADII = (0.0, 0.2, 0.0, 0.15)


def generate_suite(per_kind: int = 3, seed: int = DEFAULT_SEED,
                   kinds: Optional[Sequence[str]] = None) -> List[BenchScene]:
    """
    ``per_kind`` scenes of each kind, reproducible from ``seed``; radius 0 and > 0 alternate.

    Each kind draws from its own stream, so asking for fewer kinds gives the same scenes.
    """
    out = []
    for k_index, kind in enumerate(KINDS):
        if kinds is not None and kind not in kinds:
            continue
        rng = np.random.default_rng([seed, k_index])
        made = 0
        attempts = 0
        while made < per_kind:
            attempts += 1
            if attempts > 50 * per_kind:
                raise RuntimeError(f'scene generator {kind!r} keeps producing the wrong '
                                   f'feasibility; fix the generator')
            radius = RADII[made % len(RADII)]
            name = f'{kind}-{made + 1}'
            scene = GENERATORS[kind](rng, name, radius)
            feasible = kind not in INFEASIBLE_KINDS
            if path_exists(scene) != feasible:
                continue
            out.append(BenchScene(name, kind, scene, feasible))
            made += 1
    return out


def shipped_scenes(directory: Optional[str] = None) -> List[BenchScene]:
    """Load the scenes shipped in config/scenes/*.yaml (kind 'shipped'; 'seed' for seed.yaml)."""
    from cfs_planner.core.scene_file import load_scene
    directory = directory or default_scene_dir()
    out = []
    for path in sorted(glob.glob(os.path.join(directory, '*.yaml'))):
        scene = load_scene(path)
        stem = os.path.splitext(os.path.basename(path))[0]
        kind = 'seed' if stem == 'seed' else 'shipped'
        out.append(BenchScene(stem, kind, scene.replace(name=stem), path_exists(scene)))
    return out


def default_scene_dir() -> str:
    """config/scenes of the source tree, else the installed share directory."""
    here = os.path.dirname(os.path.abspath(__file__))
    src = os.path.normpath(os.path.join(here, '..', '..', 'config', 'scenes'))
    if os.path.isdir(src):
        return src
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('cfs_planner'), 'config', 'scenes')
    except Exception:  # noqa: BLE001 - no ament index: no shipped scenes
        return src


def scaling_scene(count: int, seed: int = DEFAULT_SEED, radius: float = 0.0) -> Scene:
    """Generate ``count`` obstacles at a fixed density (for the time-vs-obstacles plot)."""
    rng = np.random.default_rng([seed, 1000 + count])
    for _ in range(50):
        scene = gen_large(count)(rng, f'scale-{count}', radius)
        if path_exists(scene):
            return scene
    raise RuntimeError(f'no feasible scaling scene with {count} obstacles')
