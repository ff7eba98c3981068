"""The obstacles as the CFS loop sees them: convex pieces (polygon model) or circles."""
