"""The maps suite's child process: progress comes back line by line, failures come back."""
import contextlib
import io

from cfs_planner.benchmark import map_process, maps_suite
import pytest


class _Seen:
    def __init__(self):
        self.steps, self.notes = [], []

    def step(self, text, weight=1):
        self.steps.append((text, weight))

    def note(self, text):
        self.notes.append(text)


def test_tagged_lines_are_steps_and_notes_and_other_lines_are_kept():
    seen = _Seen()
    relay_lines = []
    for call in (lambda r: r.step('depot optimum\twith a tab', 2),
                 lambda r: r.note('depot: 3 pairs')):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            call(map_process._Relay())
        relay_lines.extend(buf.getvalue().splitlines())
    for line in relay_lines + ['a library printed this', '']:
        map_process._forward(line, seen)
    assert seen.steps == [('depot optimum\twith a tab', 2)]
    assert seen.notes == ['depot: 3 pairs', 'a library printed this']


def test_a_map_that_fails_in_its_process_raises_with_the_reason(tmp_path):
    missing = tmp_path / 'nowhere.yaml'
    with pytest.raises(RuntimeError) as err:
        map_process.run_map('depot', str(missing), maps_suite.QUICK_MAPS, _Seen())
    assert 'depot' in str(err.value) and 'nowhere.yaml' in str(err.value)
