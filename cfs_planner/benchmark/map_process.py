"""
One map of the maps suite in its own Python process.

A node holds one map. A benchmark process that has already planned on four other maps has
a heap no node has: late maps planned slower in the full run than alone, with the same CPU
time per plan when measured apart. Each map's run (the planner and every peer, so both sides
of every ratio) therefore happens in a new interpreter with this repository first on the
path. Its progress lines come back as they happen; its :class:`MapRun` comes back pickled.
"""
import os
import pickle
import subprocess
import sys
import tempfile
import threading

from cfs_planner.benchmark import maps_suite

_TAG = '@cfs-progress\t'   # a line of the child's stdout that is a progress report


class _Relay:
    """The child's progress: each step or note is one tagged line on stdout."""

    def step(self, text: str, weight: int = 1):
        print(f'{_TAG}step\t{weight}\t{text}', flush=True)

    def note(self, text: str):
        print(f'{_TAG}note\t0\t{text}', flush=True)


def run_map(name: str, yaml_path: str, settings: maps_suite.MapSettings, progress,
            keep_paths: bool = False, timeout: float = 900.0) -> maps_suite.MapRun:
    """Return :func:`maps_suite.run_map` of this map, run in a new Python process."""
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.normpath(os.path.join(here, '..', '..'))
    env = dict(os.environ)
    env['PYTHONPATH'] = root + os.pathsep + env.get('PYTHONPATH', '')
    with tempfile.TemporaryDirectory(prefix='cfs-map-') as tmp:
        job, result = os.path.join(tmp, 'job.pickle'), os.path.join(tmp, 'run.pickle')
        with open(job, 'wb') as f:
            pickle.dump((name, yaml_path, settings, keep_paths), f)
        with open(os.path.join(tmp, 'stderr.txt'), 'w+') as err:
            child = subprocess.Popen([sys.executable, '-m', __name__, job, result],
                                     stdout=subprocess.PIPE, stderr=err, text=True, env=env)
            watchdog = threading.Timer(timeout, child.kill)   # a hung map ends, others run
            watchdog.start()
            try:
                for line in child.stdout:
                    _forward(line.rstrip('\n'), progress)
                code = child.wait()
            finally:
                watchdog.cancel()
                if child.poll() is None:
                    child.kill()
                    child.wait()
            if code != 0:
                err.seek(0)
                tail = err.read().strip().splitlines()[-5:]
                raise RuntimeError(f'the process for {name} exited with {code}: '
                                   + ' | '.join(tail))
        with open(result, 'rb') as f:
            return pickle.load(f)


def _forward(line: str, progress):
    if not line.startswith(_TAG):
        if line.strip():
            progress.note(line)       # a library's print: shown, never lost
        return
    kind, weight, text = line[len(_TAG):].split('\t', 2)
    if kind == 'step':
        progress.step(text, int(weight))
    else:
        progress.note(text)


def main(argv) -> int:
    """Child side: read the job, run the map, write its MapRun."""
    job, result = argv
    with open(job, 'rb') as f:
        name, yaml_path, settings, keep_paths = pickle.load(f)
    maps_suite._quiet_gc()
    run = maps_suite.run_map(name, yaml_path, settings, _Relay(), keep_paths=keep_paths)
    with open(result, 'wb') as f:
        pickle.dump(run, f, protocol=pickle.HIGHEST_PROTOCOL)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
