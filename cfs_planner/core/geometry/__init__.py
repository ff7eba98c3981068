"""Planar geometry of the core: polygons, convex pieces, offsets, regions."""
