"""The global search: a visibility graph of the inflated free space and A* over it."""
