"""
Calling one benchmark function in a new Python process, as the command line would run it.

The measurements of first plans and command-line plans must not inherit the benchmark's
own process (its heap after minutes of runs, its warm caches): the function runs in a new
interpreter with this repository first on the path, and its JSON result comes back.
"""
import json
import os
import subprocess
import sys
from typing import Any

_CODE = ('import importlib, json, sys; '
         'f = getattr(importlib.import_module(sys.argv[1]), sys.argv[2]); '
         'print(json.dumps(f(*json.loads(sys.argv[3]))))')


def call(module: str, function: str, *args, timeout: float = 300.0) -> Any:
    """Return ``module.function(*args)`` run in a new Python process (args and result JSON)."""
    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ)
    root = os.path.normpath(os.path.join(here, '..', '..'))
    env['PYTHONPATH'] = root + os.pathsep + env.get('PYTHONPATH', '')
    done = subprocess.run([sys.executable, '-c', _CODE, module, function, json.dumps(args)],
                          capture_output=True, text=True, timeout=timeout, env=env, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])
