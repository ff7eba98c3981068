"""
Mutation testing of the safety-critical modules with cosmic-ray (``make mutants``, not CI).

Each argument is ``MODULE[#NAME,NAME...]=TEST[,TEST...]``: the module to mutate, optionally
only the functions or methods named (``Class.method`` or a plain name), and the fast test
files that must kill its mutants. Every module gets a fresh copy of the package and the
tests under ``--out`` (the checkout is never mutated), one cosmic-ray session, and a report
``--out/NAME.md`` that lists each surviving mutant with its diff; a summary table closes the
run. Runs under the environment that has cosmic-ray (.venv-mutants); the tests run with
``--python`` (the project's test environment).
"""
import argparse
import ast
import os
import pathlib
import re
import shutil
import subprocess
import sys
import time

from cosmic_ray.work_db import use_db, WorkDB
from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkResult

REPO = pathlib.Path(__file__).resolve().parents[1]
COPIED = ('cfs_planner', 'config', 'test', 'pytest.ini')
# Operators that make realistic bugs: off-by-one comparisons, flipped signs and tests,
# and/or, constants, skipped loops, swallowed exceptions. Excluded: the bit and power
# operators and the random variable inserters (mostly syntax-level noise here).
KEEP = re.compile(
    r'core/(ReplaceBinaryOperator_(Add_Sub|Sub_Add|Mul_Div|Div_Mul)'
    r'|ReplaceComparisonOperator_(Eq_NotEq|NotEq_Eq|Lt_LtE|LtE_Lt|Gt_GtE|GtE_Gt|Lt_GtE'
    r'|GtE_Lt|Gt_LtE|LtE_Gt|Is_IsNot|IsNot_Is)'
    r'|ReplaceUnaryOperator_(USub_UAdd|Delete_Not)'
    r'|AddNot|ReplaceAndWithOr|ReplaceOrWithAnd|ReplaceTrueWithFalse|ReplaceFalseWithTrue'
    r'|NumberReplacer|ZeroIterationForLoop|ReplaceBreakWithContinue'
    r'|ReplaceContinueWithBreak|ExceptionReplacer)$')


def parse_spec(text):
    """Return (module, names, tests) of one ``MODULE[#NAMES]=TESTS`` argument."""
    if '=' not in text:
        raise SystemExit(f'mutants: {text!r}: expected MODULE[#NAME,...]=TEST[,TEST...]')
    left, tests = text.split('=', 1)
    module, _, names = left.partition('#')
    names = [n for n in names.split(',') if n]
    tests = [t for t in tests.split(',') if t]
    for path in [module] + tests:
        if not (REPO / path).is_file():
            raise SystemExit(f'mutants: {path} does not exist (in {text!r})')
    return module, names, tests


def line_ranges(path, names):
    """Return the (first, last) lines of the functions ``names`` (qualified or plain)."""
    tree = ast.parse(path.read_text())
    found = {}

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                qual = prefix + child.name
                if isinstance(child, ast.ClassDef):
                    visit(child, qual + '.')
                else:
                    found.setdefault(qual, (child.lineno, child.end_lineno))
                    found.setdefault(child.name, (child.lineno, child.end_lineno))
    visit(tree, '')
    missing = [n for n in names if n not in found]
    if missing:
        raise SystemExit(f'mutants: {path}: no function {", ".join(missing)}')
    return [found[n] for n in names]


def filter_session(session, ranges):
    """Skip the mutants of excluded operators and, with ``ranges``, those outside them."""
    skipped = []
    with use_db(str(session), WorkDB.Mode.open) as db:
        for item in db.pending_work_items:
            for m in item.mutations:
                line = m.start_pos[0]
                if not KEEP.match(m.operator_name) or (
                        ranges and not any(a <= line <= b for a, b in ranges)):
                    skipped.append(item.job_id)
                    break
        if skipped:
            db.set_multiple_results(skipped, WorkResult(
                output='filtered by tools/mutants.py', worker_outcome=WorkerOutcome.SKIPPED))
        return db.num_work_items - len(skipped)


def run_module(spec, out, python, timeout_floor):
    """Mutate one module in its own copy; return its summary row."""
    module, names, tests = spec
    name = pathlib.Path(module).stem + ('-' + '-'.join(names) if names else '')
    work = out / f'work-{name}'
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    for item in COPIED:
        src = REPO / item
        if src.is_dir():
            shutil.copytree(src, work / item,
                            ignore=shutil.ignore_patterns('__pycache__', '.hypothesis'))
        else:
            shutil.copy(src, work / item)
    command = [python, '-m', 'pytest', '-x', '-q', '-p', 'no:cacheprovider', *tests]
    t0 = time.monotonic()
    base = subprocess.run(command, cwd=work, capture_output=True, text=True)
    baseline = time.monotonic() - t0
    if base.returncode != 0:
        raise SystemExit(f'mutants: the tests fail without any mutant ({" ".join(tests)}):\n'
                         + base.stdout[-3000:])
    timeout = max(timeout_floor, 5.0 * baseline)
    config = work / 'cosmic-ray.toml'
    config.write_text(
        '[cosmic-ray]\n'
        f'module-path = "{module}"\n'
        f'timeout = {timeout:.0f}\n'
        'excluded-modules = []\n'
        f'test-command = "{" ".join(command)}"\n'
        '[cosmic-ray.distributor]\nname = "local"\n')
    session = out / f'{name}.sqlite'
    if session.exists():
        session.unlink()
    cosmic = str(pathlib.Path(sys.executable).parent / 'cosmic-ray')
    subprocess.run([cosmic, 'init', str(config), str(session)], cwd=work, check=True)
    ranges = line_ranges(work / module, names) if names else None
    todo = filter_session(session, ranges)
    print(f'mutants: {module}{" (" + ", ".join(names) + ")" if names else ""}: {todo} '
          f'mutants, tests {" ".join(tests)} ({baseline:.1f} s each at most)', flush=True)
    subprocess.run([cosmic, 'exec', str(config), str(session)], cwd=work, check=True)
    return report(session, out / f'{name}.md', module, names, tests)


def report(session, path, module, names, tests):
    """Write the survivors of one session to ``path``; return its summary row."""
    counts = {'killed': 0, 'survived': 0, 'timeout': 0, 'incompetent': 0}
    lines = [f'# Mutants of {module}' + (f' ({", ".join(names)})' if names else ''), '',
             f'Tests: {", ".join(tests)}', '']
    with use_db(str(session), WorkDB.Mode.open) as db:
        for item, result in db.completed_work_items:
            if result.worker_outcome == WorkerOutcome.SKIPPED:
                continue
            if result.test_outcome == TestOutcome.SURVIVED:
                counts['survived'] += 1
                m = item.mutations[0]
                lines += [f'## survived: line {m.start_pos[0]}, {m.operator_name} '
                          f'(job {item.job_id})', '', '```diff', (result.diff or '').strip(),
                          '```', '']
            elif result.test_outcome == TestOutcome.INCOMPETENT:
                counts['incompetent'] += 1
            elif result.worker_outcome == WorkerOutcome.ABNORMAL:
                counts['timeout'] += 1
            else:
                counts['killed'] += 1
    path.write_text('\n'.join(lines) + '\n')
    return module + (f' ({", ".join(names)})' if names else ''), counts, path


def main(argv=None):
    """Run every module's session, then print the summary table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('specs', nargs='+', help='MODULE[#NAME,...]=TEST[,TEST...]')
    parser.add_argument('--out', default='mutants-out', help='work and report folder')
    parser.add_argument('--python', default=os.path.join('.venv', 'bin', 'python'),
                        help='the Python that runs the tests')
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='least seconds a mutant test run may take before it counts '
                             'as killed by a timeout')
    args = parser.parse_args(argv)
    specs = [parse_spec(s) for s in args.specs]
    out = (REPO / args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    for marker in ('AMENT_IGNORE', 'COLCON_IGNORE'):   # keep colcon and the linters out
        (out / marker).touch()
    python = str(pathlib.Path(args.python).absolute())
    table = ['| module | mutants | killed | timeout | incompetent | survived | report |',
             '|---|---|---|---|---|---|---|']
    for spec in specs:   # the summary grows module by module (a long run can be read early)
        module, c, path = run_module(spec, out, python, args.timeout)
        table.append(f'| {module} | {sum(c.values())} | {c["killed"]} | {c["timeout"]} | '
                     f'{c["incompetent"]} | {c["survived"]} | {path.name} |')
        (out / 'summary.md').write_text('\n'.join(table) + '\n')
    print('\n'.join(table))
    return 0


if __name__ == '__main__':
    sys.exit(main())
