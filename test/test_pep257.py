# Check docstrings as the ament_python template does.
from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=['cfs_planner', 'test', 'tools'])
    assert rc == 0, 'Found code style errors / warnings'
