"""
The ``grasp-friction`` command: ``replay``, ``solve`` and ``demo``.

``grasp-friction replay IN_BAG -o OUT_BAG``
    Solve every contacts/wrench pair of a recorded bag as the node would and
    write the node's outputs to a new bag (:mod:`grasp_friction_node.replay`).
``grasp-friction solve GRASP.yaml``
    Solve one grasp from a YAML file (or flags) and print a table or JSON.
``grasp-friction demo``
    Generate a lift/shake/tilt recording, play it live into the running node,
    record its outputs, summarise and plot them (:mod:`grasp_friction_node.demo`).

Exit codes: 0 success; 1 a user error (the message says what); 2 bad command
line; 3 ``solve`` found no forces inside every friction cone (the forces
printed are the solver's best effort); 130 interrupted.
"""

import argparse
import json
import math
from pathlib import Path
import signal
import sys
import threading

from .pipeline import PARAMETERS

PROG = 'grasp-friction'

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INFEASIBLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class UserError(Exception):
    """A problem with the user's input; printed as one line, without a traceback."""


def _bool(text):
    value = text.strip().lower()
    if value in ('true', '1', 'yes', 'on'):
        return True
    if value in ('false', '0', 'no', 'off'):
        return False
    raise argparse.ArgumentTypeError(f'expected true or false, got {text!r}')


def _add_parameter_flags(parser):
    """Add one flag per node parameter (``friction_coefficient`` -> ``--friction-coefficient``)."""
    group = parser.add_argument_group(
        'node parameters', 'Each flag overrides the same parameter of --params-file; see '
        "config/params.yaml. Defaults are the node's.")
    group.add_argument('--params-file', metavar='YAML', type=Path,
                       help="read a node parameters file ('grasp_friction_node: "
                            "ros__parameters:' or '/**:')")
    for spec in PARAMETERS:
        flag = '--' + spec.name.replace('_', '-')
        unit = f' [{spec.unit}]' if spec.unit and spec.unit not in ('1', '') else ''
        default = spec.default
        if isinstance(default, tuple):
            default = ' '.join(str(v) for v in default)
        elif isinstance(default, bool):
            default = str(default).lower()
        help_text = f'{spec.description}{unit} (default {default})'.replace('%', '%%')
        kwargs = {'dest': 'param_' + spec.name, 'default': None, 'help': help_text}
        if spec.kind == 'double':
            kwargs.update(type=float, metavar='X')
        elif spec.kind == 'integer':
            kwargs.update(type=int, metavar='N')
        elif spec.kind == 'double_array':
            kwargs.update(type=float, nargs='+', metavar='X')
        elif spec.kind == 'bool':
            kwargs.update(type=_bool, metavar='true|false')
        elif spec.kind == 'string':
            kwargs.update(choices=list(spec.choices) or None, metavar=(
                '{' + ','.join(spec.choices) + '}' if spec.choices else 'TEXT'))
        else:
            kwargs.update(nargs=3, metavar='NAME')
        group.add_argument(flag, **kwargs)


def _parameter_overrides(args):
    return {spec.name: getattr(args, 'param_' + spec.name) for spec in PARAMETERS
            if getattr(args, 'param_' + spec.name) is not None}


def _settings(args):
    from .replay import make_settings, ReplayError
    try:
        return make_settings(args.params_file, _parameter_overrides(args))
    except ReplayError as exc:
        raise UserError(str(exc)) from None


def _topic_flags(parser):
    from .replay import Topics
    d = Topics()
    group = parser.add_argument_group('topics', "Relative names resolve to '/name', as the "
                                                'node in the root namespace.')
    group.add_argument('--contacts-topic', default=d.contacts, metavar='TOPIC',
                       help=f'input contacts (default {d.contacts})')
    group.add_argument('--wrench-topic', default=d.external_wrench, metavar='TOPIC',
                       help=f'input external wrench (default {d.external_wrench})')
    group.add_argument('--normal-forces-topic', default=d.normal_forces, metavar='TOPIC',
                       help=f'output normal forces (default {d.normal_forces})')
    group.add_argument('--friction-wrench-prefix', default=d.friction_wrench, metavar='TOPIC',
                       help='output friction wrenches, finger number appended '
                            f'(default {d.friction_wrench})')


def build_parser():
    """Return the ``argparse`` parser of the ``grasp-friction`` command."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Friction forces and minimum grip of three-finger grasps: '
                               'bag replay, one-shot solve, demo.')
    sub = parser.add_subparsers(dest='command', metavar='{replay,solve,demo}')
    sub.required = True

    p = sub.add_parser(
        'replay', help='solve a recorded bag as the node would, write the outputs to a bag',
        description="Read the node's input topics from a rosbag2 bag (sqlite3 or mcap), "
                    'pair and solve them exactly as the node does (batched), and write the '
                    "node's output topics to a new bag. Nothing is written on error.")
    p.add_argument('in_bag', metavar='IN_BAG', type=Path,
                   help='bag directory (with metadata.yaml), or a .mcap / .db3 file')
    p.add_argument('-o', '--output', metavar='OUT_BAG', type=Path,
                   help='bag directory to create (must not exist)')
    p.add_argument('--storage', choices=['mcap', 'sqlite3'],
                   help='storage of OUT_BAG (default: that of IN_BAG)')
    p.add_argument('--csv', metavar='PATH', type=Path, nargs='?', const=True,
                   help='also write a table, one row per solve (default path: OUT_BAG.csv)')
    p.add_argument('--plot', metavar='PATH', type=Path, nargs='?', const=True,
                   help='also write a PNG of normal forces, friction use and required mu '
                        '(default path: OUT_BAG.png)')
    bar = p.add_mutually_exclusive_group()
    bar.add_argument('--progress', dest='progress', action='store_true', default=None,
                     help='draw a progress bar (default: when stderr is a terminal)')
    bar.add_argument('--no-progress', dest='progress', action='store_false')
    p.add_argument('-q', '--quiet', action='store_true', help='print no summary')
    _topic_flags(p)
    _add_parameter_flags(p)

    s = sub.add_parser(
        'solve', help='solve one grasp from YAML (or flags), print a table or JSON',
        description='Minimum normal forces and the friction wrench of each finger for one '
                    'grasp. Flags override the file. Units SI: m, N, N m.')
    s.add_argument('grasp', metavar='GRASP.yaml', type=Path, nargs='?',
                   help='points, normals, load, mu and limits (see examples/*.yaml)')
    s.add_argument('--points', metavar="'X,Y,Z;X,Y,Z;X,Y,Z'", type=_matrix,
                   help="contact points [m], finger by finger (write --points='...' when "
                        'the value starts with a minus)')
    s.add_argument('--normals', metavar="'X,Y,Z;X,Y,Z;X,Y,Z'", type=_matrix,
                   help='inward contact normals, finger by finger')
    s.add_argument('--load', metavar='FX,FY,FZ,MX,MY,MZ', type=_vector(6),
                   help='external wrench (f; m) [N, N m], moment about the frame origin')
    s.add_argument('--mu', nargs='+', type=float, metavar='MU',
                   help='friction coefficient: one, or one per finger')
    s.add_argument('--safety-factor', type=float, metavar='X', help='mu is divided by it')
    s.add_argument('--min-force', type=float, metavar='N', help='lower bound per finger [N]')
    s.add_argument('--max-force', type=float, metavar='N', help='upper bound per finger [N]')
    s.add_argument('--objective', metavar='NAME', help="what is minimised (default 'sum')")
    s.add_argument('--json', action='store_true', help='print JSON instead of a table')

    d = sub.add_parser(
        'demo', help='play a generated grasp recording live into the node; record, plot',
        description='Generate a lift/shake/tilt recording of a three-finger grasp, start '
                    'the node with its installed parameters, play the recording into it at '
                    'its recorded rate, record the outputs to a bag, print a summary and '
                    'write a plot.')
    d.add_argument('-o', '--output', metavar='DIR', type=Path, default=Path('demo_output'),
                   help="where the outputs go (default ./demo_output; a previous demo's "
                        'outputs there are replaced)')
    d.add_argument('--duration', type=float, default=8.0, metavar='S',
                   help='length of the recording [s] (default 8)')
    d.add_argument('--rate', type=float, default=100.0, metavar='HZ',
                   help='rate of the recorded external wrench (default 100)')
    d.add_argument('--contacts-rate', type=float, default=25.0, metavar='HZ',
                   help='rate of the recorded contacts (default 25)')
    d.add_argument('--params-file', type=Path, metavar='YAML',
                   help='node parameters (default: the installed config/params.yaml)')
    d.add_argument('--timeout', type=float, default=30.0, metavar='S',
                   help='give up if the node is not up after this long (default 30)')
    return parser


def _matrix(text):
    """Parse three points ``'x,y,z;x,y,z;x,y,z'`` (or nine numbers) into rows."""
    values = _vector(9)(text.replace(';', ','))
    return [values[0:3], values[3:6], values[6:9]]


def _vector(n):
    def parse(text):
        try:
            values = [float(v) for v in text.replace(' ', ',').split(',') if v]
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected {n} comma-separated numbers, '
                                             f'got {text!r}') from None
        if len(values) != n:
            raise argparse.ArgumentTypeError(f'expected {n} comma-separated numbers, '
                                             f'got {len(values)} in {text!r}')
        return values
    return parse


# -- replay -----------------------------------------------------------------------------

def _cmd_replay(args):
    from .replay import replay, ReplayError, Topics
    settings = _settings(args)
    out = args.output
    csv, plot = args.csv, args.plot
    if (csv is True or plot is True) and out is None:
        raise UserError('--csv and --plot without a PATH need -o OUT_BAG (their default '
                        'paths are OUT_BAG.csv and OUT_BAG.png)')
    if csv is True:
        csv = out.with_name(out.name + '.csv')
    if plot is True:
        plot = out.with_name(out.name + '.png')
    if out is None and csv is None and plot is None:
        raise UserError('nothing to write: give -o OUT_BAG, --csv PATH or --plot PATH')
    topics = Topics(contacts=args.contacts_topic, external_wrench=args.wrench_topic,
                    normal_forces=args.normal_forces_topic,
                    friction_wrench=args.friction_wrench_prefix)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    try:
        summary = replay(args.in_bag, out, settings=settings, topics=topics,
                         storage=args.storage, csv=csv, plot=plot, progress=progress)
    except ReplayError as exc:
        raise UserError(str(exc)) from None
    if not args.quiet:
        print('\n'.join(summary.lines()))
    return EXIT_OK


# -- solve ------------------------------------------------------------------------------

#: Keys of a GRASP.yaml file.
SOLVE_KEYS = ('description', 'frame_id', 'points', 'normals', 'load', 'mu', 'safety_factor',
              'min_force', 'max_force', 'objective')


def load_grasp_file(path):
    """
    Return the mapping of a GRASP.yaml file (keys :data:`SOLVE_KEYS`).

    Raises
    ------
    UserError
        Missing file, bad YAML, not a mapping, an unknown key.

    """
    import yaml
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise UserError(f'cannot read {path}: {exc.strerror}') from None
    except UnicodeDecodeError as exc:
        raise UserError(f'{path} is not UTF-8 text ({exc.reason} at byte {exc.start})') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise UserError(f'{path} is not valid YAML: {" ".join(str(exc).split())}') from None
    if not isinstance(data, dict):
        raise UserError(f'{path}: expected a mapping with keys points, normals, load, mu')
    unknown = sorted(set(map(str, data)) - set(SOLVE_KEYS))
    if unknown:
        raise UserError(f'{path}: unknown key(s) {", ".join(unknown)}; '
                        f'expected {", ".join(SOLVE_KEYS)}')
    return data


def solve_problem(data, where='input'):
    """
    Solve one grasp described by a GRASP.yaml mapping; return ``(problem, GripResult)``.

    ``problem`` holds the numpy inputs used (``points``, ``normals``, ``load``,
    ``mu`` and the limits).

    Raises
    ------
    UserError
        A missing or malformed entry, or a grasp the library rejects
        (:class:`~grasp_friction_node.GraspError`, e.g. a singular grasp).

    """
    import numpy as np

    from . import Grasp, GraspError

    def array(key, shape):
        if data.get(key) is None:
            raise UserError(f'{where}: missing {key!r} (in the file or with --{key})')
        try:
            value = np.asarray(data[key], dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise UserError(f'{where}: {key!r} must be numbers, got {data[key]!r}') from None
        if value.shape != shape:
            raise UserError(f'{where}: {key!r} must have shape {shape}, got {value.shape}')
        return value

    points = array('points', (3, 3))
    normals = array('normals', (3, 3))
    load = array('load', (6,))
    if data.get('mu') is None:
        raise UserError(f"{where}: missing 'mu' (in the file or with --mu)")
    try:
        mu = np.atleast_1d(np.asarray(data['mu'], dtype=float))
    except (TypeError, ValueError, OverflowError):
        raise UserError(f"{where}: 'mu' must be one number or three, got {data['mu']!r}") from None
    if mu.shape not in ((1,), (3,)):
        raise UserError(f"{where}: 'mu' must be one number or three, got {mu.tolist()}")
    mu = np.broadcast_to(mu, (3,)).copy()
    limits = {}
    for key, default in (('safety_factor', 1.0), ('min_force', 0.0), ('max_force', math.inf)):
        value = data.get(key, default)
        try:
            limits[key] = float(value)
        except (TypeError, ValueError, OverflowError):
            raise UserError(f'{where}: {key!r} must be a number, got {value!r}') from None
    limits['objective'] = str(data.get('objective') or 'sum')
    try:
        grasp = Grasp(points, normals)
        result = grasp.min_normal_forces(load, mu, **limits)
    except GraspError as exc:
        raise UserError(f'{where}: {exc}') from None
    except ValueError as exc:  # bad mu or limits, as the solver reports them
        raise UserError(f'{where}: {exc}') from None
    problem = {'description': str(data.get('description') or ''),
               'frame_id': str(data.get('frame_id') or ''), 'points': points,
               'normals': grasp.normals, 'load': load, 'mu': mu, **limits}
    return problem, result


def _finite(value):
    value = float(value)
    return value if math.isfinite(value) else None


def solve_report(problem, result):
    """Return the JSON-ready dict of a solve (non-finite numbers become ``null``)."""
    import numpy as np
    fingers = []
    for i in range(3):
        fw = np.asarray(result.friction_wrenches[i], dtype=float)
        fingers.append({
            'finger': i + 1,
            'point': problem['points'][i].tolist(),
            'normal': problem['normals'][i].tolist(),
            'mu': float(problem['mu'][i]),
            'normal_force': _finite(result.normal_forces[i]),
            'friction_force': _finite(np.linalg.norm(fw[:3])),
            'friction_wrench': [_finite(v) for v in fw],
            'slip_margin': _finite(result.slip_margin[i]),
            'friction_use': _finite(result.friction_use[i]),
        })
    return {
        'description': problem['description'],
        'frame_id': problem['frame_id'],
        'load': problem['load'].tolist(),
        'safety_factor': problem['safety_factor'],
        'min_force': _finite(problem['min_force']),
        'max_force': _finite(problem['max_force']),
        'objective': problem['objective'],
        'status': str(result.status),
        'required_mu': _finite(result.required_mu),
        'best_effort': bool(result.best_effort),
        'total_normal_force': _finite(np.sum(result.normal_forces)),
        'fingers': fingers,
    }


def format_table(report, title=''):
    """Return the human-readable table of a :func:`solve_report` dict."""
    def num(v, fmt='.4f'):
        return '-' if v is None else format(v, fmt)

    lines = []
    if title or report['description']:
        lines.append(' '.join(x for x in (report['description'], f'({title})' if title else '')
                              if x))
    mus = sorted({f['mu'] for f in report['fingers']})
    if len(mus) == 1:
        mu_text = f'{mus[0]:g}'
    else:
        mu_text = ', '.join(f"{f['mu']:g}" for f in report['fingers'])
    lines.append(f"mu {mu_text}, safety factor {report['safety_factor']:g}, normal force "
                 f"in [{num(report['min_force'], 'g')}, "
                 f"{'inf' if report['max_force'] is None else format(report['max_force'], 'g')}]"
                 f" N, objective {report['objective']}")
    lines.append('')
    head = (f"{'finger':>6}  {'N [N]':>10}  {'|F| [N]':>10}  {'F = (fx, fy, fz) [N]':>30}  "
            f"{'slip margin':>11}  {'|F|/(mu N)':>10}")
    lines.append(head)
    lines.append('-' * len(head))
    for f in report['fingers']:
        fx, fy, fz = f['friction_wrench'][:3]
        vec = f'({num(fx)}, {num(fy)}, {num(fz)})'
        lines.append(f"{f['finger']:>6}  {num(f['normal_force']):>10}  "
                     f"{num(f['friction_force']):>10}  {vec:>30}  "
                     f"{num(f['slip_margin']):>11}  {num(f['friction_use']):>10}")
    lines.append('')
    lines.append(f"total normal force  {num(report['total_normal_force'])} N")
    lines.append(f"required mu         {num(report['required_mu'])}")
    status = report['status'] + (' (best effort: some finger is outside its friction cone)'
                                 if report['best_effort'] else '')
    lines.append(f'status              {status}')
    return '\n'.join(lines)


def _cmd_solve(args):
    data = {}
    where = 'flags'
    if args.grasp is not None:
        data = load_grasp_file(args.grasp)
        where = str(args.grasp)
    for key in ('points', 'normals', 'load', 'safety_factor', 'min_force', 'max_force',
                'objective'):
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    if args.mu is not None:
        data['mu'] = args.mu
    problem, result = solve_problem(data, where)
    report = solve_report(problem, result)
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    else:
        print(format_table(report, '' if args.grasp is None else str(args.grasp)))
    return EXIT_OK if report['status'] == 'optimal' else EXIT_INFEASIBLE


# -- demo -------------------------------------------------------------------------------

def _cmd_demo(args):
    from .demo import DemoError, run_demo
    try:
        return run_demo(args.output, duration=args.duration, rate=args.rate,
                        contacts_rate=args.contacts_rate, params_file=args.params_file,
                        timeout=args.timeout)
    except DemoError as exc:
        raise UserError(str(exc)) from None


COMMANDS = {'replay': _cmd_replay, 'solve': _cmd_solve, 'demo': _cmd_demo}


def main(argv=None):
    """Run ``grasp-friction`` with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    # SIGTERM unwinds like Ctrl-C, so that partial outputs are removed and the demo's
    # node is stopped.
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return COMMANDS[args.command](args)
    except UserError as exc:
        print(f'{PROG} {args.command}: error: {exc}', file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f'{PROG} {args.command}: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _terminate(signum, frame):
    raise KeyboardInterrupt(f'signal {signum}')


if __name__ == '__main__':
    sys.exit(main())
