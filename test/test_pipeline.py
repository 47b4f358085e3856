"""
The node's rules without ROS: settings, pairing, basis reuse, counters, diagnostics.

Messages are rosbags dataclasses (what the bag replay feeds the pipeline); every
answer is checked against a direct call of the library.
"""

import math
from pathlib import Path
import re

from grasp_friction_node import Grasp
from grasp_friction_node.messages import contacts_from_pose_array, point_cloud2_data
from grasp_friction_node.messages import point_cloud2_fields
from grasp_friction_node.pipeline import ANSWERED, CONTACTS, ERROR_LEVEL, EXTERNAL_WRENCH
from grasp_friction_node.pipeline import check_parameter, FRAME_MISMATCH, INFEASIBLE
from grasp_friction_node.pipeline import INVALID, OK, OUTCOMES, pair_decision, pair_events
from grasp_friction_node.pipeline import PARAMETERS, Pipeline, Settings, SINGULAR, STALE
from grasp_friction_node.pipeline import WAITING, WARN
from grasp_friction_node.scenario import quaternion_from_z_axis
from hypothesis import given, settings as hsettings, strategies as st
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores
import yaml

ROOT = Path(__file__).resolve().parents[1]
TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
R3 = math.sqrt(3) / 2
P2 = np.array([[1.0, 0, 0], [-0.5, R3, 0], [-0.5, -R3, 0]])  # the paper's Example 2
N2 = -P2
X2 = np.array([0, 0, -10.0, 0, 0, 0])
# A generic grasp: a thumb and two fingers on a 35 mm cylinder, tilted normals.
PG = np.array([[0.035, 0.0, 0.01], [-0.03, 0.018, -0.005], [-0.028, -0.02, 0.004]])
NG = np.array([[-1.0, 0.05, -0.1], [0.85, -0.5, 0.05], [0.8, 0.6, 0.0]])


def header(stamp_ns, frame='object'):
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nanosec), frame_id=frame)


def poses(points, normals, stamp_ns=1_000_000_000, frame='object'):
    """Make a rosbags PoseArray whose orientations' z axes are ``normals``."""
    out = []
    for p, q in zip(points, quaternion_from_z_axis(np.asarray(normals, float))):
        out.append(T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](*map(float, p)),
            orientation=T['geometry_msgs/msg/Quaternion'](*map(float, q))))
    return T['geometry_msgs/msg/PoseArray'](header=header(stamp_ns, frame), poses=out)


def cloud(points, normals, stamp_ns=1_000_000_000, frame='object', layout='pcl'):
    """Make a rosbags PointCloud2 of the contacts."""
    fields, step = point_cloud2_fields(layout)
    data = point_cloud2_data(points, normals, layout)
    return T['sensor_msgs/msg/PointCloud2'](
        header=header(stamp_ns, frame), height=1, width=len(points), is_bigendian=False,
        point_step=step, row_step=step * len(points), is_dense=True,
        data=np.frombuffer(data, np.uint8),
        fields=[T['sensor_msgs/msg/PointField'](name=n, offset=o, datatype=d, count=1)
                for n, o, d in fields])


def wrench(w, stamp_ns=1_000_000_000, frame='object'):
    """Make a rosbags WrenchStamped ``(f; m)``."""
    V = T['geometry_msgs/msg/Vector3']
    return T['geometry_msgs/msg/WrenchStamped'](header=header(stamp_ns, frame), wrench=T[
        'geometry_msgs/msg/Wrench'](force=V(*map(float, w[:3])), torque=V(*map(float, w[3:]))))


def expected(points, normals, load, s=Settings(), via_pose_array=True):
    """
    Call the library directly with the settings' solver parameters.

    With ``via_pose_array`` the normals are first sent through a PoseArray's
    quaternions, as the node receives them (a last-bit difference in a normal
    moves the solver's answer by more than 1e-9).
    """
    if via_pose_array:
        c = contacts_from_pose_array(poses(points, normals))
        points, normals = c.points, c.normals
    return Grasp(points, normals).min_normal_forces(
        load, s.mu, safety_factor=s.safety_factor, min_force=s.min_normal_force,
        max_force=s.max_normal_force, objective=s.objective)


def assert_matches(result, ref, tol=1e-9):
    scale = max(1.0, float(np.abs(ref.normal_forces).max()))
    np.testing.assert_allclose(result.normal_forces, ref.normal_forces, atol=tol * scale)
    np.testing.assert_allclose(result.friction_wrenches, ref.friction_wrenches, atol=tol * scale)
    np.testing.assert_allclose(result.slip_margin, ref.slip_margin, atol=1e-7)
    assert result.status == ref.status


def check_invariant(pipe):
    c = pipe.counters
    assert c.received_contacts + c.received_wrench == sum(getattr(c, k) for k in OUTCOMES)


# -- settings ----------------------------------------------------------------------------

def test_defaults_are_valid_and_match_the_table():
    s = Settings()
    assert s.validate() == ''
    for spec in PARAMETERS:
        assert getattr(s, spec.name) == spec.default, spec.name
    assert [spec.name for spec in PARAMETERS] == list(s.as_mapping())


def test_params_yaml_holds_every_parameter_with_its_default_and_a_comment():
    text = (ROOT / 'config' / 'params.yaml').read_text()
    params = yaml.safe_load(text)['grasp_friction_node']['ros__parameters']
    assert set(params) == {spec.name for spec in PARAMETERS}
    assert Settings.from_mapping(params) == Settings()
    lines = text.splitlines()
    for spec in PARAMETERS:
        i = next(k for k, ln in enumerate(lines) if ln.strip().startswith(spec.name + ':'))
        assert lines[i - 1].strip().startswith('#'), f'{spec.name} has no comment'


def test_node_doc_lists_every_parameter():
    doc = (ROOT / 'docs' / 'node.md').read_text()
    for spec in PARAMETERS:
        assert f'`{spec.name}`' in doc, spec.name


@pytest.mark.parametrize('changes, match', [
    ({'friction_coefficient': [0.5, 0.5]}, 'friction_coefficient must have 1 or 3 values'),
    # values of the wrong type: a reason, not a TypeError (rcl gives None for an empty list)
    ({'friction_coefficient': None}, 'must be a number or a list of 1 or 3 numbers, got None'),
    ({'friction_coefficient': 'abc'}, 'must be a number or a list of 1 or 3 numbers'),
    ({'friction_coefficient': True}, 'friction_coefficient must be a number, got True'),
    ({'friction_coefficient': [0.5, 'x', 0.5]}, "must be a number, got 'x'"),
    ({'joint_names': None}, 'joint_names must be a list of 3 names, got None'),
    ({'joint_names': 'abc'}, "joint_names must be a list of 3 names, got 'abc'"),
    ({'joint_names': 5}, 'joint_names must be a list of 3 names'),
    ({'safety_factor': 10 ** 400}, r'safety_factor must be finite, got 1000.*\.\.\.'),
    ({'objective': 3}, 'objective must be a string, got 3'),
    ({'friction_coefficient': [0.0]}, r'friction_coefficient must be > 0'),
    ({'friction_coefficient': [0.5, math.nan, 0.5]}, 'must be finite'),
    ({'friction_coefficient': [11.0]}, 'must be <= 10'),
    ({'friction_coefficient': [0.5, 1e-7, 0.5]},
     r'friction_coefficient / safety_factor must be at least 1e-06, got 1e-07'),
    ({'friction_coefficient': [1e-5], 'safety_factor': 50.0},
     r'friction_coefficient / safety_factor must be at least 1e-06'),
    ({'safety_factor': 0.5}, 'safety_factor must be >= 1'),
    ({'min_normal_force': 5.0, 'max_normal_force': 5.0}, 'max_normal_force .* must exceed'),
    ({'max_normal_force': 0.0}, 'max_normal_force must be > 0'),
    ({'objective': 'fastest'}, 'objective must be one of'),
    ({'contacts_type': 'laser'}, 'contacts_type must be one of'),
    ({'on_infeasible': 'panic'}, 'on_infeasible must be one of'),
    ({'stamp_tolerance': -1.0}, 'stamp_tolerance must be >= 0'),
    ({'qos': 'fast'}, 'qos must be one of'),
    ({'qos_depth': 0}, 'qos_depth must be >= 1'),
    ({'qos_depth': 2.5}, 'qos_depth must be an integer'),
    ({'normals_point_into_object': 1}, 'must be true or false'),
    ({'markers_rate': 0.0}, 'markers_rate must be > 0'),
    ({'diagnostics_rate': 1000.0}, 'diagnostics_rate must be <= 100'),
    ({'joint_names': ['a', 'b']}, 'joint_names must have 3 names'),
    ({'joint_names': ['a', 'a', 'b']}, 'joint_names must be distinct'),
    ({'joint_names': ['a', 'b,c', 'd']}, 'without commas'),
])
def test_bad_settings_give_a_reason(changes, match):
    reason = Settings().with_changes(changes).validate()
    assert reason
    assert re.search(match, reason), reason
    with pytest.raises(ValueError, match=match):
        Settings.from_mapping(changes)
    pipe = Pipeline()
    assert pipe.update_settings(Settings().with_changes(changes)) == reason
    assert pipe.settings == Settings()


def test_scalar_mu_and_three_mu():
    assert Settings.from_mapping({'friction_coefficient': 0.7}).mu.tolist() == [0.7] * 3
    s = Settings.from_mapping({'friction_coefficient': [0.4, 0.5, 0.6]})
    assert s.mu.tolist() == [0.4, 0.5, 0.6]
    assert check_parameter('nope', 1) == "unknown parameter 'nope'"
    with pytest.raises(ValueError, match='unknown parameter'):
        Settings().with_changes({'nope': 1})


# -- pairing rule ----------------------------------------------------------------------------

def test_pair_decision():
    assert pair_decision(100, 150, 50) == (True, 150)
    assert pair_decision(150, 100, 50) == (True, 150)
    assert pair_decision(100, 151, 50) == (False, 151)
    assert pair_decision(0, 10**18, 0) == (True, 10**18)      # static contacts
    assert pair_decision(5, 5, 0) == (True, 5)


def test_pair_events_by_hand():
    ev = [(EXTERNAL_WRENCH, 10), (EXTERNAL_WRENCH, 20), (CONTACTS, 25), (EXTERNAL_WRENCH, 40),
          (CONTACTS, 100), (EXTERNAL_WRENCH, 101)]
    got = [(p.outcome, p.contacts_index, p.wrench_index, p.stamp_ns)
           for p in pair_events(ev, tolerance_ns=10)]
    assert got == [(WAITING, None, 0, 10), (WAITING, None, 1, 20), (ANSWERED, 2, 1, 25),
                   (STALE, 2, 3, 40), (STALE, 4, 3, 100), (ANSWERED, 4, 5, 101)]
    with pytest.raises(ValueError, match='event kind'):
        pair_events([('odometry', 1)], 10)


@hsettings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(1, 200)), min_size=1, max_size=40),
       st.integers(0, 60))
def test_pipeline_follows_pair_events(stream, tol_ms):
    """The pipeline answers exactly the messages the pure pairing rule pairs."""
    events = [(CONTACTS if c else EXTERNAL_WRENCH, ms * 1_000_000) for c, ms in stream]
    rule = pair_events(events, tol_ms * 1_000_000)
    pipe = Pipeline(Settings(stamp_tolerance=tol_ms * 1e-3))
    for (kind, stamp), pairing in zip(events, rule):
        out = (pipe.on_contacts(poses(PG, NG, stamp)) if kind == CONTACTS
               else pipe.on_wrench(wrench([0.1, 0.2, -3, 0.01, 0, 0], stamp)))
        assert out.kind == pairing.outcome
        if out.kind == ANSWERED:
            assert out.result.stamp_ns == pairing.stamp_ns
    check_invariant(pipe)


# -- answers ---------------------------------------------------------------------------------

def test_example2_answer_matches_library():
    pipe = Pipeline()
    out = pipe.on_contacts(poses(P2, N2, 1_000_000_000))
    assert out.kind == WAITING and not out.publish
    out = pipe.on_wrench(wrench(X2, 1_010_000_000))
    assert out.kind == ANSWERED and out.publish
    r = out.result
    ref = expected(P2, N2, X2)
    assert_matches(r, ref)
    # by hand: symmetric, each finger holds a third of the weight at mu N_i
    np.testing.assert_allclose(r.normal_forces, [10 / 3 / 0.5] * 3, rtol=1e-6)
    np.testing.assert_allclose(r.friction_wrenches[:, 2], [10 / 3] * 3, rtol=1e-6)
    np.testing.assert_allclose(X2 + (r.normal_forces[:, None] * Grasp(P2, N2).nu).sum(0)
                               + r.friction_wrenches.sum(0), 0, atol=1e-9)   # eq. (2)
    assert r.stamp_ns == 1_010_000_000 and r.frame_id == 'object'
    assert r.trigger == EXTERNAL_WRENCH
    assert r.margin == pytest.approx(Grasp(P2, N2).margin)
    assert r.solve_time > 0
    assert pipe.counters.answered == 1 and pipe.counters.waiting == 1
    check_invariant(pipe)


def test_point_cloud_contacts_give_the_same_answer():
    a = Pipeline()
    b = Pipeline(Settings(contacts_type='point_cloud2'))
    a.on_contacts(poses(PG, NG))
    b.on_contacts(cloud(PG, NG))
    load = np.array([0.3, -0.2, -4.0, 0.02, 0.01, -0.005])
    ra = a.on_wrench(wrench(load)).result
    rb = b.on_wrench(wrench(load)).result
    # float32 cloud: agreement to single precision
    np.testing.assert_allclose(rb.normal_forces, ra.normal_forces, rtol=1e-4)
    assert_matches(rb, expected(np.float32(PG), np.float32(NG), load, via_pose_array=False))


def test_new_contacts_trigger_a_solve_with_the_latest_wrench():
    pipe = Pipeline()
    load = np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0])
    assert pipe.on_wrench(wrench(load, 2_000_000_000)).kind == WAITING
    out = pipe.on_contacts(poses(PG, NG, 2_020_000_000))
    assert out.kind == ANSWERED and out.result.trigger == CONTACTS
    assert out.result.stamp_ns == 2_020_000_000
    assert_matches(out.result, expected(PG, NG, load))


def test_basis_reuse_and_warm_start_while_contacts_unchanged():
    pipe = Pipeline()
    rng = np.random.default_rng(5)
    pipe.on_contacts(poses(PG, NG))
    results = []
    for k in range(8):
        load = np.concatenate([rng.normal(0, 2, 3), rng.normal(0, 0.05, 3)])
        if k == 4:   # same geometry, new stamp: still reused
            out = pipe.on_contacts(poses(PG, NG, 1_000_000_000 + k))
            assert out.result.basis_reused
        out = pipe.on_wrench(wrench(load, 1_000_000_000 + k))
        assert out.kind == ANSWERED
        results.append((load, out.result))
    assert not results[0][1].basis_reused and not results[0][1].warm_started
    assert all(r.basis_reused and r.warm_started for _, r in results[1:])
    for load, r in results:   # warm or cold, the same answer
        assert_matches(r, expected(PG, NG, load), tol=1e-7)
    moved = PG + [0.001, 0, 0]
    out = pipe.on_contacts(poses(moved, NG, 1_000_000_100))
    assert not out.result.basis_reused and not out.result.warm_started
    assert_matches(out.result, expected(moved, NG, results[-1][0]), tol=1e-7)


def test_replay_reproduces_the_node_exactly():
    """Two pipelines fed the same stream agree bit for bit (the node vs the bag replay)."""
    rng = np.random.default_rng(11)
    msgs = [poses(PG, NG, 5)]
    for k in range(12):
        msgs.append(wrench(np.concatenate([rng.normal(0, 3, 3), rng.normal(0, 0.05, 3)]), 5))
    a, b = Pipeline(), Pipeline()
    for m in msgs:
        feed = 'on_contacts' if hasattr(m, 'poses') else 'on_wrench'
        ra, rb = getattr(a, feed)(m).result, getattr(b, feed)(m).result
        if ra is not None:
            np.testing.assert_array_equal(ra.normal_forces, rb.normal_forces)
            np.testing.assert_array_equal(ra.friction_wrenches, rb.friction_wrenches)
    assert a.counters == b.counters


def test_flipped_normals_parameter():
    load = np.array([0.2, 0.0, -3.0, 0.0, 0.01, 0.0])
    pipe = Pipeline(Settings(normals_point_into_object=False))
    pipe.on_contacts(poses(PG, -NG))
    c = contacts_from_pose_array(poses(PG, -NG))
    ref = expected(c.points, -c.normals, load, via_pose_array=False)
    assert_matches(pipe.on_wrench(wrench(load)).result, ref)
    np.testing.assert_allclose(ref.normal_forces, expected(PG, NG, load).normal_forces,
                               rtol=1e-6)


def test_settings_change_takes_effect_on_the_next_solve():
    pipe = Pipeline()
    load = np.array([0.0, 0.5, -3.0, 0.0, 0.0, 0.01])
    pipe.on_contacts(poses(PG, NG))
    first = pipe.on_wrench(wrench(load)).result
    new = Settings(friction_coefficient=(0.9, 0.8, 0.9), safety_factor=1.5,
                   min_normal_force=1.0)
    assert pipe.update_settings(new) == ''
    second = pipe.on_wrench(wrench(load)).result
    assert not second.warm_started
    assert_matches(second, expected(PG, NG, load, new))
    assert not np.allclose(first.normal_forces, second.normal_forces)
    # flipping the orientation rebuilds the grasp from the latest contacts
    assert pipe.update_settings(Settings(normals_point_into_object=False)) == ''
    out = pipe.on_wrench(wrench(load))
    assert out.kind == ANSWERED and not out.result.basis_reused
    c = contacts_from_pose_array(poses(PG, NG))
    assert_matches(out.result, expected(c.points, -c.normals, load, via_pose_array=False))


# -- infeasible ------------------------------------------------------------------------------

HEAVY = np.array([0.0, 0.0, -500.0, 0.0, 0.0, 0.0])   # more than 3 x 100 N x mu can hold


@pytest.mark.parametrize('policy', ['best_effort', 'max_force', 'none'])
def test_infeasible_policies(policy):
    pipe = Pipeline(Settings(on_infeasible=policy))
    pipe.on_contacts(poses(P2, N2))
    out = pipe.on_wrench(wrench(HEAVY))
    ref = expected(P2, N2, HEAVY)
    assert ref.status == 'infeasible'
    assert pipe.counters.infeasible_solves == 1
    r = out.result
    assert r.status == 'infeasible' and r.best_effort
    assert r.required_mu == pytest.approx(ref.required_mu)
    if policy == 'none':
        assert out.kind == INFEASIBLE and not out.publish
        assert pipe.counters.infeasible == 1
    else:
        assert out.kind == ANSWERED and out.publish
        assert pipe.counters.answered == 1
    if policy == 'best_effort':
        assert_matches(r, ref)
    if policy == 'max_force':
        assert r.normal_forces.tolist() == [100.0] * 3 and r.policy == 'max_force'
        g = Grasp(P2, N2)
        np.testing.assert_allclose(r.friction_wrenches, g.friction_wrenches(HEAVY, [100.0] * 3),
                                   atol=1e-9)
        np.testing.assert_allclose(r.friction_use, (500 / 3) / (0.5 * 100), rtol=1e-9)
        assert (r.slip_margin < 0).all()
    assert np.isfinite(r.normal_forces).all()
    assert pipe.diagnostics().level == ERROR_LEVEL
    check_invariant(pipe)


# -- bad input -------------------------------------------------------------------------------

def bad_contacts():
    """Yield ``(label, contacts message, expected outcome, reason pattern)``."""
    yield 'two contacts', poses(PG[:2], NG[:2]), INVALID, 'expected 3 contacts, got 2'
    nan = PG.copy()
    nan[1, 2] = math.nan
    yield 'nan point', poses(nan, NG), INVALID, 'not finite'
    m = poses(PG, NG)
    q = m.poses[0].orientation
    q.x = q.y = q.z = q.w = 0.0
    yield 'zero quaternion', m, INVALID, 'zero length'
    same = PG.copy()
    same[2] = same[1]
    yield 'coincident', poses(same, NG), INVALID, 'coincide'
    line = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]])
    yield 'collinear', poses(line, NG), INVALID, 'collinear'
    # tangent planes all contain the z axis: they do not meet in one point
    pts = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, -1.0, 0]])
    nrm = np.array([[0, 1.0, 0], [1.0, 0, 0], [1.0, -1.0, 0]])
    yield 'singular', poses(pts, nrm), SINGULAR, 'singularity margin'


@pytest.mark.parametrize('label, msg, kind, match', list(bad_contacts()),
                         ids=[b[0] for b in bad_contacts()])
def test_bad_contacts_are_counted_then_recovered(label, msg, kind, match):
    pipe = Pipeline()
    load = np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0])
    pipe.on_contacts(poses(PG, NG))
    assert pipe.on_wrench(wrench(load)).kind == ANSWERED
    out = pipe.on_contacts(msg)
    assert out.kind == kind and out.result is None and not out.publish
    assert match in out.reason
    report = pipe.diagnostics()
    assert report.level == ERROR_LEVEL and kind in report.message
    # the unusable contacts are the latest: wrenches are not answered with the old ones
    out = pipe.on_wrench(wrench(load))
    assert out.kind == kind and out.result is None
    assert getattr(pipe.counters, kind) == 2
    # the next good contacts are answered normally
    out = pipe.on_contacts(poses(PG, NG))
    assert out.kind == ANSWERED
    assert_matches(out.result, expected(PG, NG, load))
    assert pipe.diagnostics().level == WARN     # recovered, but the window had errors
    pipe.on_wrench(wrench(load))
    assert pipe.diagnostics().level == OK
    check_invariant(pipe)


def test_bad_point_clouds():
    pipe = Pipeline(Settings(contacts_type='point_cloud2'))
    short = cloud(PG, NG)
    short.data = short.data[:-5]
    out = pipe.on_contacts(short)
    assert out.kind == INVALID and 'need 144' in out.reason
    missing = cloud(PG, NG)
    missing.fields = missing.fields[:4]
    assert "missing field 'normal_y'" in pipe.on_contacts(missing).reason
    out = pipe.on_contacts(poses(PG, NG))     # a message of the wrong type altogether
    assert out.kind == INVALID and 'unreadable' in out.reason
    zero = NG.copy()
    zero[0] = 0
    assert 'zero length' in pipe.on_contacts(cloud(PG, zero)).reason
    pipe.on_wrench(wrench([0, 0, -1, 0, 0, 0]))
    assert pipe.on_contacts(cloud(PG, NG)).kind == ANSWERED
    check_invariant(pipe)


def test_bad_wrench_frame_and_stamps():
    pipe = Pipeline()
    load = [0.0, 0.0, -2.0, 0.0, 0.0, 0.0]
    pipe.on_contacts(poses(PG, NG, 10_000_000_000, 'object'))
    out = pipe.on_wrench(wrench([math.nan, 0, 0, 0, 0, 0], 10_000_000_000))
    assert out.kind == INVALID and 'not finite' in out.reason
    assert pipe.on_contacts(poses(PG, NG, 10_000_000_000)).kind == INVALID  # wrench unusable
    out = pipe.on_wrench(wrench(load, 10_000_000_000, 'tool0'))
    assert out.kind == FRAME_MISMATCH and "'tool0'" in out.reason and "'object'" in out.reason
    out = pipe.on_wrench(wrench(load, 10_050_000_001))
    assert out.kind == STALE and 'stamp_tolerance 0.05 s' in out.reason
    assert pipe.diagnostics().level == WARN
    out = pipe.on_wrench(wrench(load, 10_050_000_000))      # tolerance is inclusive
    assert out.kind == ANSWERED and out.result.stamp_ns == 10_050_000_000
    c = pipe.counters
    assert (c.invalid, c.frame_mismatch, c.stale, c.answered) == (2, 1, 1, 1)
    check_invariant(pipe)


def test_static_contacts_pair_with_any_wrench():
    pipe = Pipeline(Settings(stamp_tolerance=0.0))
    pipe.on_contacts(poses(PG, NG, 0))
    for t in (1, 10**9, 10**15):
        out = pipe.on_wrench(wrench([0, 0, -1, 0, 0, 0], t))
        assert out.kind == ANSWERED and out.result.stamp_ns == t


def test_diagnostics_values():
    pipe = Pipeline()
    report = pipe.diagnostics()
    assert report.level == WARN and 'waiting' in report.message
    pipe.on_contacts(poses(P2, N2))
    pipe.on_wrench(wrench(X2))
    report = pipe.diagnostics()
    assert report.level == OK
    values = dict(report.values)
    ref = expected(P2, N2, X2)
    assert float(values['required_mu']) == pytest.approx(ref.required_mu, rel=1e-5)
    for i in range(3):
        slip, force = values[f'slip_margin_{i + 1}'], values[f'normal_force_{i + 1}']
        assert float(slip) == pytest.approx(ref.slip_margin[i], rel=1e-5, abs=1e-6)
        assert float(force) == pytest.approx(ref.normal_forces[i], rel=1e-5)
    assert float(values['singularity_margin']) == pytest.approx(Grasp(P2, N2).margin, rel=1e-5)
    assert float(values['solve_time_ms']) > 0
    assert values['status'] == 'optimal'
    for key in ('received_contacts', 'received_wrench', 'answered', 'invalid', 'stale',
                'frame_mismatch', 'singular', 'infeasible', 'infeasible_solves', 'waiting'):
        assert key in values
    assert (values['answered'], values['waiting']) == ('1', '1')
