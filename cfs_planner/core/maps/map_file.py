"""
map_server map files: a YAML naming an image, read into a :class:`~.grid.GridMap`.

The semantics are Nav2 map_server's (nav2_map_server/src/map_io.cpp), so a map file means
here what it means to a ROS robot:

- keys ``image`` (relative to the YAML's folder), ``resolution`` (m per cell), ``origin``
  ``[x, y, yaw]`` (the lower-left corner of the lower-left pixel; only yaw 0 is supported),
  ``occupied_thresh``, ``free_thresh``, ``negate`` (default 0) and ``mode`` (``trinary``,
  the default, ``scale`` or ``raw``); other keys are ignored, as map_server ignores them;
- a pixel's shade s in [0, 1] is its value over the maximum (colour channels averaged; in
  trinary mode an alpha channel is averaged in as well), and p = 1 - s (p = s with
  ``negate``) is its occupancy probability;
- trinary: p > occupied_thresh is occupied (100), p < free_thresh is free (0), else unknown
  (-1); scale: the same, except that the band between becomes 1..99 linearly and a pixel
  that is not opaque is unknown; raw: the pixel value itself when 0..100, else unknown;
- the image's top row is the map's highest y (the grid's last row).

Images are read with Pillow (PGM, PNG and whatever else it knows). Every problem raises
:class:`~cfs_planner.core.scene.SceneError` naming the file and the problem. No ROS here.
"""
import math
import os
from typing import Any

from cfs_planner.core.maps.grid import FREE, GridMap, OCCUPIED, UNKNOWN
from cfs_planner.core.scene import SceneError
from cfs_planner.core.yaml_file import read_yaml
import numpy as np
from PIL import Image, UnidentifiedImageError

MODES = ('trinary', 'scale', 'raw')
REQUIRED_KEYS = ('image', 'resolution', 'origin', 'occupied_thresh', 'free_thresh')


def _number(data, key: str, source: str) -> float:
    value = data.get(key)
    if value is None:
        raise SceneError(f'{source}: {key}: missing field')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f'{source}: {key}: expected a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise SceneError(f'{source}: {key}: must be a finite number, got {value}')
    return value


def _origin(data, source: str):
    value = data.get('origin')
    if (not isinstance(value, list) or len(value) != 3
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
        raise SceneError(f'{source}: origin: expected three numbers [x, y, yaw], '
                         f'got {value!r}')
    x, y, yaw = (float(v) for v in value)
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise SceneError(f'{source}: origin: must be finite numbers, got {value!r}')
    if yaw != 0.0:
        raise SceneError(f'{source}: origin: a rotated map (yaw {yaw:g} rad) is not '
                         f'supported; only yaw 0')
    return (x, y)


def _negate(data, source: str) -> bool:
    value = data.get('negate', 0)
    if value in (0, 1):   # map_server reads an int, or else a bool
        return bool(value)
    raise SceneError(f'{source}: negate: expected 0 or 1, got {value!r}')


def _mode(data, source: str) -> str:
    value = data.get('mode', 'trinary')
    if value not in MODES:
        raise SceneError(f'{source}: mode: expected one of {", ".join(MODES)}, '
                         f'got {value!r}')
    return value


def _read_image(path: str, source: str):
    """Return (pixels (rows, cols, channels), whether the last channel is alpha, maximum)."""
    where = f'{source}: image {path}'
    try:
        with Image.open(path) as image:
            image.load()
            mode = image.mode
            if mode == 'P':
                image = image.convert('RGBA' if 'transparency' in image.info else 'RGB')
            elif mode == 'PA':
                image = image.convert('RGBA')
            elif mode == '1':
                image = image.convert('L')
            elif mode not in ('L', 'LA', 'RGB', 'RGBA') and not mode.startswith('I'):
                image = image.convert('RGB')
            pixels = np.asarray(image)
            bands = image.getbands()
    except FileNotFoundError:
        raise SceneError(f'{where}: no such file') from None
    except IsADirectoryError:
        raise SceneError(f'{where}: is a directory, not an image') from None
    except UnidentifiedImageError:
        raise SceneError(f'{where}: not an image (Pillow cannot identify it)') from None
    except Image.DecompressionBombError as err:
        raise SceneError(f'{where}: too large ({err})') from None
    except (OSError, SyntaxError, ValueError) as err:
        # Pillow raises OSError ("image file is truncated", "broken data stream") and, for
        # some malformed headers, SyntaxError or ValueError.
        raise SceneError(f'{where}: cannot read the image ({err})') from None
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    top = 65535 if (mode.startswith('I') and pixels.max(initial=0) > 255) else 255
    has_alpha = 'A' in bands
    return pixels, has_alpha, top


def _lookup(total: np.ndarray, channels: int, top: int, rule) -> np.ndarray:
    """Apply ``rule(shade)`` to every possible channel sum once, then index by the sums."""
    shades = np.arange(channels * top + 1, dtype=np.float64) / (channels * top)
    return rule(shades)[total]


def _cells(pixels, has_alpha, top, mode, negate, occupied, free) -> np.ndarray:
    """map_server's pixel -> cell value rule (a lookup table over the channel sums)."""
    colour = pixels[:, :, :-1] if has_alpha else pixels
    if mode == 'raw':
        def raw(shade):
            value = np.rint(shade * 255.0)
            return np.where(value <= OCCUPIED, value, UNKNOWN).astype(np.int8)
        return _lookup(colour.sum(axis=2, dtype=np.int64), colour.shape[2], top, raw)

    def rule(shade):
        p = shade if negate else 1.0 - shade
        if mode == 'scale':
            cells = np.clip(np.rint((p - free) / (occupied - free) * 100.0),
                            FREE, OCCUPIED).astype(np.int8)
        else:
            cells = np.full(p.shape, UNKNOWN, dtype=np.int8)
        cells[p > occupied] = OCCUPIED
        cells[p < free] = FREE
        return cells
    if mode == 'trinary' and has_alpha:
        # map_server averages the alpha (opacity) in with the colour channels here.
        return _lookup(pixels.sum(axis=2, dtype=np.int64), pixels.shape[2], top, rule)
    cells = _lookup(colour.sum(axis=2, dtype=np.int64), colour.shape[2], top, rule)
    if has_alpha:   # scale mode: a pixel that is not opaque is unknown
        cells[pixels[:, :, -1] < top] = UNKNOWN
    return cells


def _read(data: Any, source: str, folder: str):
    """Return (GridMap, image path) from a parsed map YAML."""
    if not isinstance(data, dict):
        raise SceneError(f'{source}: expected a map_server map (a mapping with '
                         f'{", ".join(REQUIRED_KEYS)}), got {type(data).__name__}')
    image = data.get('image')
    if image is None:
        raise SceneError(f'{source}: image: missing field')
    if not isinstance(image, str) or not image.strip():
        raise SceneError(f'{source}: image: expected a file name, got {image!r}')
    resolution = _number(data, 'resolution', source)
    if resolution <= 0:
        raise SceneError(f'{source}: resolution: must be > 0, got {resolution:g}')
    origin = _origin(data, source)
    occupied = _number(data, 'occupied_thresh', source)
    free = _number(data, 'free_thresh', source)
    if not (0.0 <= free < occupied <= 1.0):
        raise SceneError(f'{source}: occupied_thresh ({occupied:g}) must be above '
                         f'free_thresh ({free:g}), both in [0, 1]')
    negate = _negate(data, source)
    mode = _mode(data, source)
    path = os.path.join(folder, os.path.expanduser(image))
    pixels, has_alpha, top = _read_image(path, source)
    cells = _cells(pixels, has_alpha, top, mode, negate, occupied, free)
    # The image's top row is the highest y: the grid's row 0 is the image's last row.
    return GridMap(cells[::-1], resolution, origin, source), path


def map_from_dict(data: Any, source: str = '<map>', folder: str = '.') -> GridMap:
    """Build a GridMap from a parsed map YAML; ``image`` is relative to ``folder``."""
    return _read(data, source, folder)[0]


def load_map_and_image(yaml_path):
    """Read a map_server YAML and its image: return (GridMap, the image's path)."""
    source = str(yaml_path)
    data = read_yaml(yaml_path, 'a map_server map: image, resolution, origin, '
                                'occupied_thresh, free_thresh')
    return _read(data, source, os.path.dirname(os.path.abspath(source)))


def load_map(yaml_path) -> GridMap:
    """Read a map_server YAML and its image into a GridMap; raise SceneError on any problem."""
    return load_map_and_image(yaml_path)[0]
