"""
The node's /diagnostics: one DiagnosticStatus per published Path, built from plain values.

:func:`plan_status` says how a plan went (OK, WARN when not converged, ERROR with an empty
path) and :func:`withdrawal_status` why a published plan was withdrawn (WARN, status
``withdrawn``); both give ``(level, message, values)``, which :func:`diagnostic_array`
wraps for publishing.
"""
from typing import Dict, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

Status = Tuple[bytes, str, Dict[str, object]]


def diagnostic_array(name: str, level: bytes, message: str, values: Dict[str, object],
                     stamp, hardware_id: str = '') -> DiagnosticArray:
    """Wrap one DiagnosticStatus (``level`` e.g. DiagnosticStatus.OK) in an array."""
    status = DiagnosticStatus()
    status.level = level
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [status]
    return msg


def diagnostic_values(msg: DiagnosticArray) -> Dict[str, str]:
    """Return the key values of the first status of a DiagnosticArray as a dict."""
    return {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}


def plan_status(outcome, snap, trigger: str) -> Status:
    """Describe a published plan (a :class:`~cfs_planner.ros.world.Outcome` of ``snap``)."""
    result = outcome.result
    ok = outcome.ok
    time_s = result.time_s if result is not None and result.time_s else outcome.elapsed_s
    time_ms = 1000.0 * time_s
    path = outcome.path
    values = {
        'status': outcome.status,
        'trigger': trigger,
        'planning_time_ms': f'{time_ms:.1f}',
        'iterations': result.iterations if result is not None else 0,
        'path_length': f'{result.length:.4f}' if ok else 'nan',
        'num_points': len(path),
        'obstacle_count': len(snap.obstacles),
        'start': f'[{snap.start[0]:.4f}, {snap.start[1]:.4f}]',
        'goal': f'[{snap.goal[0]:.4f}, {snap.goal[1]:.4f}]',
        'converged': bool(result is not None and result.converged),
        'reason': outcome.reason,
    }
    if snap.map_conversion_s is not None:   # the newest change was a map: its conversion
        values['map_conversion_ms'] = f'{1000.0 * snap.map_conversion_s:.2f}'
    if ok and result.converged:
        return DiagnosticStatus.OK, (
            f'plan ok: {len(path)} points, length {result.length:.3f} m, '
            f'{result.iterations} iterations, {time_ms:.0f} ms'), values
    if ok:
        return DiagnosticStatus.WARN, (
            f'plan ok but not converged ({outcome.reason}): {len(path)} points, length '
            f'{result.length:.3f} m, {time_ms:.0f} ms'), values
    return DiagnosticStatus.ERROR, (
        f'no plan ({outcome.status}): {outcome.reason}; published an empty path'), values


def withdrawal_status(problem: str, obstacle_count: int) -> Status:
    """Describe the withdrawal of a published plan that a new obstacle crosses."""
    values = {'status': 'withdrawn', 'trigger': 'obstacles', 'num_points': 0,
              'obstacle_count': obstacle_count, 'reason': problem}
    return (DiagnosticStatus.WARN,
            f'withdrew the published plan until the replan: {problem}', values)
