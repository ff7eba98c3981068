"""The CFS loop's first reference path: straight, or from the global search, resampled."""
