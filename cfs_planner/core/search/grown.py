"""
The grown free space a roadmap tests its lines against: made whole, or a base's less a cut.

The search's visibility tests run against the free space grown by a float tolerance. A
roadmap built from scratch prepares that region and its boundary. One built by adding
obstacles (Roadmap.with_added) keeps its base's prepared boundary and takes the new
obstacles shrunk by the same tolerance as its cut: a line from a covered point that meets
neither stays inside the base's region and out of the cut, so inside the region less the
cut, and one that meets either leaves that region or touches its boundary. The same answers
without the overlay; the region itself is made only when asked for (the sure-blocked test,
a free space of several parts).
"""
from cfs_planner.core.geometry.polygon import object_array
from cfs_planner.core.geometry.region import minus_local
import numpy as np
import shapely


class GrownFree:
    """
    A grown free space: ``root`` (prepared) less ``cut`` (prepared, or None).

    ``edge`` is the root's boundary, prepared: a segment that starts inside and never
    meets it stays inside (GEOS answers that through a segment index and stops at the first
    hit, several times faster than ``covers`` of a line with a free space of many holes).
    """

    def __init__(self, region):
        """Take ``region`` whole (no cut)."""
        shapely.prepare(region)
        self.root = self._region = region
        self.edge = shapely.boundary(region)
        shapely.prepare(self.edge)
        self.cut = None
        self._parts = _prepared_parts(region)

    @classmethod
    def cut_from(cls, base: 'GrownFree', shrunk) -> 'GrownFree':
        """Return ``base`` less ``shrunk`` (new obstacles shrunk by the tolerance)."""
        out = cls.__new__(cls)
        out.root, out.edge = base.root, base.edge
        out.cut = shrunk if base.cut is None else shapely.union_all([base.cut, shrunk])
        shapely.prepare(out.cut)
        out._region = out._parts = None
        return out

    @property
    def region(self):
        """Return the region itself (after a cut made on first use, by a local cut)."""
        if self._region is None:
            region = minus_local(self.root, self.cut)
            shapely.prepare(region)
            self._region = region
        return self._region

    @property
    def parts(self):
        """Return the parts of :attr:`region` (prepared when more than one)."""
        if self._parts is None:
            self._parts = _prepared_parts(self.region)
        return self._parts

    def parts_known(self) -> bool:
        """Tell whether :attr:`parts` costs nothing (made already)."""
        return self._parts is not None

    def meets(self, lines) -> np.ndarray:
        """Tell for each line (its first end covered) whether it meets the boundary."""
        if self.cut is None:
            return shapely.intersects(self.edge, lines)
        # The cut first (a few polygons): the lines it stops skip the larger boundary.
        hit = shapely.intersects(self.cut, lines)
        rest = (~hit).nonzero()[0]
        hit[rest] = shapely.intersects(self.edge, lines[rest])
        return hit

    def covers(self, points) -> np.ndarray:
        """Tell for each point (shapely points) whether the region covers it."""
        out = shapely.covers(self.root, points)
        if self.cut is not None:
            out &= ~shapely.contains_properly(self.cut, points)
        return out

    def covers_point(self, point) -> bool:
        """Tell whether the region covers one shapely point."""
        return bool(self.root.covers(point)) and (
            self.cut is None or not self.cut.contains_properly(point))


def _prepared_parts(region):
    if isinstance(region, shapely.Polygon):     # its only part
        return object_array([region])
    parts = shapely.get_parts(region)
    if len(parts) > 1:
        shapely.prepare(parts)
    return parts
