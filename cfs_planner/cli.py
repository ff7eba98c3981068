"""
The command line: ``python -m cfs_planner plan SCENE.yaml ...`` and ``... bench``.

``plan`` loads every scene file first (a bad file or option stops everything before any
planning, exit 2, with one line naming the file, the field and the problem), then plans
each scene and prints one line (or one JSON object) per scene. ``bench`` hands over to
:mod:`cfs_planner.benchmark`, imported only when asked for (it has heavier dependencies).
No ROS here.
"""
import argparse
import contextlib
from dataclasses import replace
import importlib
import json
import math
import os
import sys
from typing import List, Optional, Sequence

from cfs_planner.core.config import INITIALIZATIONS, OBSTACLE_MODELS, PlannerConfig
from cfs_planner.core.scene import SceneError

EXIT_OK = 0          # every scene planned: each has a collision-free path
EXIT_NO_PATH = 1     # some scene has no valid path; its status says why
EXIT_USAGE = 2       # a bad scene file or a bad option; nothing was planned

# Command-line option of each PlannerConfig field it sets (for error messages).
OPTION_OF_FIELD = {
    'num_waypoints': '--waypoints',
    'obstacle_model': '--obstacle-model',
    'initialization': '--initialization',
    'weight_length': '--weight-length',
    'weight_reference': '--weight-reference',
    'weight_smoothness': '--weight-smoothness',
    'max_iterations': '--max-iterations',
    'tolerance': '--tolerance',
    'time_budget': '--time-budget',
    'path_resolution': '--path-resolution',
}

DESCRIPTION = """\
Convex Feasible Set (CFS) path planning for polygonal scenes: a path of points from
start to goal that is collision-free segment by segment, close to the shortest."""

PLAN_DESCRIPTION = """\
Plan a path for each scene file and print one line per scene (or, with --json, one
JSON object per line). Every scene file is read and checked before any planning."""

PLAN_EPILOG = """\
scene file (YAML):
  frame_id: map                                  # optional, default map
  map: ../maps/depot.yaml                        # optional map_server map, relative to
                                                 # this file's folder
  allow_unknown: false                           # optional: unknown cells are obstacles
  bounds: {min: [0.0, 0.0], max: [10.0, 6.0]}    # optional with a map (its extent)
  start: [0.0, 0.0]
  goal: [10.0, 0.0]
  robot_radius: 0.0                              # optional, default 0 (a point)
  obstacles:                                     # polygons, either orientation; with a
    - {id: 1, points: [[2, 0], [3, 4], [4, 4], [5, 0]]}   # map they add to its cells

--json prints one object per scene and line with the keys scene (the file), name,
status, path ([[x, y], ...] from start to goal, empty unless ok), length (metres, null
unless ok), iterations, time_s (the planning time, without reading files or converting
a map), map_time_s (reading and converting the scene's map; 0 without a map, and 0 when
an earlier scene of the same run had converted it), converged and reason (one sentence).

--path-resolution M adds points along the path so that no segment is longer than M
metres (after the optimisation). Default: the map's resolution on map scenes (what
Nav2's planners return), off (the planned waypoints) on polygon scenes; 0 turns it off.

--plot OUT.png with one scene writes OUT.png; with several scenes it writes
OUT-<scene>.png for each (the scene file's name without .yaml, next to OUT.png).
The extension chooses the format (png, svg, pdf).

examples:
  python -m cfs_planner plan config/scenes/seed.yaml
  python -m cfs_planner plan config/scenes/*.yaml --json
  python -m cfs_planner plan config/scenes/seed.yaml --obstacle-model circle \\
      --initialization straight --waypoints 10 --plot seed.png
  python -m cfs_planner plan config/scenes/disc_robot.yaml --robot-radius 0.2
  python -m cfs_planner plan config/scenes/maps/depot.yaml --start 3 2.5 --goal 25 11 \\
      --plot depot.png

exit status:
  0  every scene planned: each has a collision-free path
  1  some scene has no valid path (its status says why: start_in_collision,
     goal_in_collision, no_path, not_converged, solver_failed)
  2  a bad scene file, map file or option (one line on stderr names the file
     or option, the field and the problem); files and options are all checked
     before any planning"""

TOP_EPILOG = """\
exit status: 0 success, 1 some scene has no valid path, 2 bad input or option.
Run 'python -m cfs_planner plan --help' for the scene file format and examples."""


class UsageError(Exception):
    """A bad option or file: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f'{self.prog}: error: {_one_line(message)} (see --help)\n')


def _one_line(text) -> str:
    return ' '.join(str(text).split())


def _prog() -> str:
    name = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ''
    return 'python -m cfs_planner' if name in ('', '__main__.py', '-m', '-c') else name


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'must be a finite number, got {text!r}')
    return value


def _non_negative(text: str) -> float:
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {text}')
    return value


def _positive(text: str) -> float:
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {text}')
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer, got {text!r}') from None


def add_plan_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``plan`` (scene files and the configuration) to a parser."""
    defaults = PlannerConfig()
    parser.add_argument('scenes', nargs='+', metavar='SCENE.yaml', help='scene files to plan')
    group = parser.add_argument_group('planner configuration')
    group.add_argument('--waypoints', type=_integer, default=defaults.num_waypoints,
                       metavar='N', help='interior points between start and goal '
                                         '(default %(default)s)')
    group.add_argument('--obstacle-model', choices=OBSTACLE_MODELS,
                       default=defaults.obstacle_model,
                       help="polygon: exact convex pieces; circle: the seed paper's small "
                            'enclosing circles (default %(default)s)')
    group.add_argument('--initialization', choices=INITIALIZATIONS,
                       default=defaults.initialization,
                       help='global: a collision-free path from a visibility-graph search; '
                            "straight: the seed paper's straight line (default %(default)s)")
    group.add_argument('--robot-radius', type=_non_negative, metavar='R',
                       help='radius of the disc robot in metres (overrides the files)')
    group.add_argument('--start', type=_number, nargs=2, metavar=('X', 'Y'),
                       help='start position in metres (overrides the files)')
    group.add_argument('--goal', type=_number, nargs=2, metavar=('X', 'Y'),
                       help='goal position in metres (overrides the files)')
    group.add_argument('--path-resolution', type=_non_negative, metavar='M',
                       help='longest segment of the returned path in metres, points '
                            "added after the optimisation; 0: off (default: the map's "
                            'resolution on map scenes, off otherwise)')
    group.add_argument('--weight-length', type=_number, default=defaults.weight_length,
                       metavar='A', help='weight of the squared segment lengths, > 0 '
                                         '(default %(default)s)')
    group.add_argument('--weight-reference', type=_number, default=defaults.weight_reference,
                       metavar='B', help='weight of the distance to the previous iterate '
                                         '(default %(default)s)')
    group.add_argument('--weight-smoothness', type=_number,
                       default=defaults.weight_smoothness, metavar='C',
                       help='weight of the squared second differences (default %(default)s)')
    group.add_argument('--max-iterations', type=_integer, default=defaults.max_iterations,
                       metavar='K', help='CFS iterations, one QP each (default %(default)s)')
    group.add_argument('--tolerance', type=_number, default=defaults.tolerance, metavar='TOL',
                       help='stop when the relative cost decrease falls below this '
                            '(default %(default)s)')
    group.add_argument('--time-budget', type=_positive, default=defaults.time_budget,
                       metavar='SECONDS', help='time limit per plan (default: none)')
    out = parser.add_argument_group('output')
    out.add_argument('--json', action='store_true',
                     help='one JSON object per scene and line instead of text')
    out.add_argument('--plot', metavar='OUT.png',
                     help='draw each plan (several scenes: OUT-<scene>.png each)')


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of ``python -m cfs_planner`` with its subcommands."""
    parser = _Parser(prog=_prog(), description=DESCRIPTION, epilog=TOP_EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest='command', metavar='COMMAND', required=True,
                                     parser_class=_Parser)
    plan = commands.add_parser('plan', help='plan paths for scene files',
                               description=PLAN_DESCRIPTION, epilog=PLAN_EPILOG,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    add_plan_arguments(plan)
    commands.add_parser('bench', add_help=False,
                        help='measure quality and speed against baselines '
                             '(cfs_planner.benchmark; see bench --help)')
    return parser


def config_from_args(args) -> PlannerConfig:
    """Build and validate the PlannerConfig; a bad value raises UsageError naming the option."""
    config = PlannerConfig(num_waypoints=args.waypoints, weight_length=args.weight_length,
                           weight_reference=args.weight_reference,
                           weight_smoothness=args.weight_smoothness,
                           obstacle_model=args.obstacle_model,
                           initialization=args.initialization,
                           max_iterations=args.max_iterations, tolerance=args.tolerance,
                           time_budget=args.time_budget,
                           path_resolution=getattr(args, 'path_resolution', None))
    try:
        return config.validate()
    except ValueError as err:
        text = str(err)
        field, _, problem = text.partition(': ')
        if field in OPTION_OF_FIELD:
            raise UsageError(f'{OPTION_OF_FIELD[field]}: {problem}') from None
        raise UsageError(text) from None


def plot_paths(out: str, scene_files: Sequence[str]) -> List[str]:
    """Name the picture of each scene: OUT itself for one scene, else OUT-<scene>.ext."""
    if len(scene_files) == 1:
        return [out]
    root, ext = os.path.splitext(out)
    names, seen = [], {}
    for path in scene_files:
        stem = os.path.splitext(os.path.basename(path))[0] or 'scene'
        seen[stem] = seen.get(stem, 0) + 1
        suffix = stem if seen[stem] == 1 else f'{stem}-{seen[stem]}'
        names.append(f'{root}-{suffix}{ext or ".png"}')
    return names


def _check_plot_target(out: str) -> None:
    ext = os.path.splitext(out)[1].lower()
    if ext not in ('', '.png', '.svg', '.pdf'):
        raise UsageError(f'--plot: unsupported picture format {ext!r} (use .png, .svg or .pdf)')
    directory = os.path.dirname(out) or '.'
    if not os.path.isdir(directory):
        raise UsageError(f'--plot: directory {directory} does not exist')
    if not os.access(directory, os.W_OK):
        raise UsageError(f'--plot: directory {directory} is not writable')


def _finite_or_none(value):
    return float(value) if value is not None and math.isfinite(value) else None


def result_record(scene_path: str, scene, result, map_time_s: float = 0.0) -> dict:
    """Return the JSON object of one plan (the keys --json prints)."""
    return {
        'scene': scene_path,
        'name': scene.name,
        'status': str(result.status),
        'path': [[float(x), float(y)] for x, y in result.path] if result.ok else [],
        'length': _finite_or_none(result.length) if result.ok else None,
        'iterations': int(result.iterations),
        'time_s': float(result.time_s),
        'map_time_s': float(map_time_s),
        'converged': bool(result.converged),
        'reason': result.reason,
    }


def result_line(scene_path: str, result, map_time_s: float = 0.0) -> str:
    """Return the human-readable line of one plan."""
    ms = result.time_s * 1e3
    its = f'{result.iterations} iteration{"" if result.iterations == 1 else "s"}'
    timing = f'{ms:.1f} ms' + (f', map {map_time_s * 1e3:.1f} ms' if map_time_s else '')
    if result.ok:
        return (f'{scene_path}: ok, length {result.length:.3f} m, {len(result.path)} points, '
                f'{its}, {timing}')
    return f'{scene_path}: {result.status} ({its}, {timing}): {_one_line(result.reason)}'


def load_scenes(args, maps=None):
    """Read every scene file (maps through ``maps``, a MapCache); return (files, scenes)."""
    from cfs_planner.core.maps.layer import MapCache
    from cfs_planner.core.scene_file import load_scene_file

    maps = MapCache() if maps is None else maps
    files, scenes = [], []
    for path in args.scenes:
        scene_file = load_scene_file(path, maps=maps)
        files.append(scene_file)
        scenes.append(scene_file.to_scene(start=args.start, goal=args.goal,
                                          robot_radius=args.robot_radius))
    return files, scenes


def _scene_config(config: PlannerConfig, scene_file, args) -> PlannerConfig:
    """Return the configuration of one scene: a map scene's path is as dense as its cells."""
    if args.path_resolution is not None or scene_file.map_layer is None:
        return config
    return replace(config, path_resolution=scene_file.map_layer.grid.resolution).validate()


def run_plan(args) -> int:
    """Run the ``plan`` subcommand on parsed arguments; return the exit status."""
    config = config_from_args(args)
    if args.plot:
        _check_plot_target(args.plot)
    files, scenes = load_scenes(args)
    pictures = plot_paths(args.plot, args.scenes) if args.plot else [None] * len(scenes)

    from cfs_planner.core.planner import plan  # after the input checks: it is the heavy import
    status = EXIT_OK
    for path, scene_file, scene, picture in zip(args.scenes, files, scenes, pictures):
        scene_config = _scene_config(config, scene_file, args)
        try:
            # Library chatter (OSQP writes through sys.stdout) must not corrupt --json lines.
            with contextlib.redirect_stdout(sys.stderr):
                result = plan(scene, scene_config)
        except SceneError as err:  # anything else is a bug and keeps its traceback
            raise UsageError(f'{path}: {err}') from None
        map_time = scene_file.map_time_s
        if args.json:
            print(json.dumps(result_record(path, scene, result, map_time), allow_nan=False),
                  flush=True)
        else:
            print(result_line(path, result, map_time), flush=True)
        if not result.ok:
            status = EXIT_NO_PATH
        if picture is not None:
            from cfs_planner.plotting import plot_plan
            try:
                grid = scene_file.map_layer.grid if scene_file.map_layer is not None else None
                plot_plan(scene, result, out_path=picture, config=scene_config, grid=grid)
            except (OSError, ValueError) as err:
                raise UsageError(f'--plot: cannot write {picture}: {err}') from None
            if not args.json:
                print(f'{path}: picture written to {picture}', flush=True)
    return status


def run_bench(argv: Sequence[str]) -> int:
    """Hand ``bench`` over to cfs_planner.benchmark (add_arguments / run)."""
    prog = f'{_prog()} bench'
    try:
        benchmark = importlib.import_module('cfs_planner.benchmark')
    except ModuleNotFoundError as err:
        if err.name in ('cfs_planner.benchmark', 'cfs_planner'):
            raise UsageError('bench: the benchmark is not available '
                             '(module cfs_planner.benchmark is not installed)') from None
        raise UsageError(f'bench: the benchmark needs the Python module {err.name!r}, which '
                         f'is not installed in this environment (see README: make bench)'
                         ) from None
    missing = [name for name in ('add_arguments', 'run') if not hasattr(benchmark, name)]
    if missing:
        raise UsageError(f'bench: cfs_planner.benchmark does not provide '
                         f'{" and ".join(m + "()" for m in missing)} yet')
    parser = _Parser(prog=prog, description=(benchmark.__doc__ or '').strip() or None,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    benchmark.add_arguments(parser)
    args = parser.parse_args(list(argv))
    return int(benchmark.run(args) or 0)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line; return the exit status (0 ok, 1 no valid path, 2 bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == 'bench':
            return run_bench(argv[1:])
        args = build_parser().parse_args(argv)
        return run_plan(args)
    except (UsageError, SceneError) as err:
        print(f'{_prog()}: error: {_one_line(err)}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f'{_prog()}: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (piped into head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
