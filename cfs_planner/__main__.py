"""Entry point of ``python -m cfs_planner`` (see :mod:`cfs_planner.cli`)."""
import sys

from cfs_planner.cli import main

if __name__ == '__main__':
    sys.exit(main())
