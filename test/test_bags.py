"""Bags: both readers, rosbag2 v9 metadata, check/repair, replay round trip, re-estimation."""

import json
from pathlib import Path
import signal
import subprocess
import time

from btsmc_ros.bags import tool as bagtool
from btsmc_ros.bags.writer import BagWriter
from btsmc_ros.nodes.convert import stamp_ns
from dds import bag_story, Procs, read_bag, ROOT, ros_env, VENV, wait_for
from mcap.reader import make_reader
import numpy as np
import pytest
import yaml

B = VENV / 'bin'


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory):
    """Record a 5 s lockstep run of the whole node set."""
    d = tmp_path_factory.mktemp('lockstep')
    r = subprocess.run(['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--mode', 'lockstep',
                        '--duration', '5', '--record', str(d / 'bag'), '--logs', str(d / 'logs')],
                       env=ros_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    return d / 'bag'


def mcap_messages(bag):
    out = {}
    for f in sorted(Path(bag).glob('*.mcap')):
        with open(f, 'rb') as fh:
            for schema, channel, msg in make_reader(fh).iter_messages():
                out.setdefault(channel.topic, []).append(msg.data)
    return out


def test_every_bag_reads_with_both_readers_and_matches_v9(lockstep_bag):
    meta = yaml.safe_load((lockstep_bag / 'metadata.yaml').read_text())
    assert bagtool.validate_metadata(meta) == []
    assert meta['rosbag2_bagfile_information']['ros_distro'] == 'jazzy'
    assert bagtool.check(lockstep_bag) == []
    a = read_bag(lockstep_bag)
    b = mcap_messages(lockstep_bag)
    assert set(a) == set(b)
    for topic in a:
        assert [raw for _, raw, _ in a[topic]] == b[topic], topic
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}
    assert counts == {t: len(v) for t, v in a.items()}
    # Every node's per-step topic holds every step: the recorder was matched with each
    # publisher before sim_robot's first step (recorder/ready).
    for topic in ('/odom', '/disturbance', '/cmd_vel', '/reference', '/disturbance_estimate',
                  '/state_estimate'):
        assert len({stamp_ns(m.header.stamp) for _, _, m in a[topic]}) == 501, \
            (topic, bag_story(lockstep_bag))
    assert len(a['/controller_state']) == 501, bag_story(lockstep_bag)


def test_check_finds_a_doctored_metadata(lockstep_bag, tmp_path):
    bag = tmp_path / 'bag'
    subprocess.run(['cp', '-r', str(lockstep_bag), str(bag)], check=True)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    info['topics_with_message_count'][0]['message_count'] += 1
    info['topics_with_message_count'][1]['topic_metadata']['type_description_hash'] = 'RIHS01_0'
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    problems = bagtool.check(bag)
    assert any('metadata says' in p for p in problems)
    assert any('type hash RIHS01_0' in p for p in problems)
    r = subprocess.run([B / 'btsmc-bag', 'check', bag], capture_output=True, text=True)
    assert r.returncode == 1 and 'MISMATCH' in r.stdout


@pytest.mark.load_free
def test_killed_recorder_leaves_a_bag_that_repair_restores(tmp_path):
    procs = Procs(ros_env(), tmp_path / 'logs')
    try:
        bag = tmp_path / 'bag'
        rec = procs.start('recorder', B / 'recorder', '--ros-args', '-p', f'bag.path:={bag}')
        time.sleep(1.5)
        # Four simulated seconds a second: the chunks fill four times as fast.
        sim = procs.start('sim_robot', B / 'sim_robot', '--ros-args', '-p',
                          'lockstep.min_odom_subscribers:=1', '-p', 'clock.mode:=scaled',
                          '-p', 'clock.rate_factor:=4.0')
        assert wait_for(lambda: len(list(bag.glob('*.mcap'))) and
                        (bag / 'bag_0.mcap').stat().st_size > 150_000, 30.0)
        rec.send_signal(signal.SIGKILL)
        rec.wait(5)
        # Cleanup only: stopped cleanly, sim_robot would wait ACK_SECONDS for the dead
        # recorder to acknowledge.
        sim.kill()
        sim.wait(5)
    finally:
        procs.stop_all()
    problems = bagtool.check(bag)
    assert any('no summary/footer' in p for p in problems)
    # Before repair the flushed chunks are already readable sequentially.
    before = bagtool.scan_mcap(bag / 'bag_0.mcap')
    n_before = sum(before.counts.values())
    assert n_before > 500
    r = subprocess.run([B / 'btsmc-bag', 'check', '--repair', bag], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (bag / 'bag_0.mcap.broken').is_file()
    after = read_bag(bag)
    assert sum(len(v) for v in after.values()) == n_before  # nothing written is lost
    assert sum(len(v) for v in mcap_messages(bag).values()) == n_before


def _replay_and_record(src, tmp_path, name, rate, stamped=True):
    procs = Procs(ros_env(), tmp_path / name / 'logs')
    out = tmp_path / name / 'bag'
    try:
        # Lockstep bags carry TwistStamped commands (nodes.sh sets cmd_vel_stamped).
        rec = procs.start('recorder', B / 'recorder', '--ros-args', '-p', 'use_sim_time:=true',
                          '-p', f'bag.path:={out}', '-p', f'cmd_vel_stamped:={stamped}')
        time.sleep(1.0)
        rep = procs.start('replay', B / 'replay', '--ros-args', '-p', f'replay.bag:={src}',
                          '-p', f'replay.rate:={rate}', '-p', 'replay.wait_subscribers:=1')
        rep.wait(120)
        assert rep.returncode == 0, procs.log('replay')
        time.sleep(0.5)
        procs.stop(rec)
    finally:
        procs.stop_all()
    return read_bag(out)


@pytest.mark.quiet
@pytest.mark.parametrize('rate', [1.0, 4.0])
def test_replay_round_trip_same_bytes_same_order(lockstep_bag, tmp_path, rate):
    orig = read_bag(lockstep_bag)
    again = _replay_and_record(lockstep_bag, tmp_path, f'x{rate:g}', rate)
    assert set(again) == set(orig)
    for topic, msgs in orig.items():
        raws = [raw for _, raw, _ in again[topic]]
        want = [raw for _, raw, _ in msgs]
        if topic == '/diagnostics':
            # Several publishers, so no order at equal times; the second recorder adds its
            # own reports; and the CDR padding after odd-length strings is not carried
            # byte for byte by the middleware: compare contents, as multisets.
            want = sorted(repr(m) for _, _, m in msgs)
            mine = set(want)
            raws = sorted(r for r in (repr(m) for _, _, m in again[topic]) if r in mine)
        assert raws == want, topic
    # Time offsets from the first message, in bag time, within 75 ms of wall time for 99 %
    # of the messages and 100 ms for all (the recorder stamps arrivals with a /clock-driven
    # clock, which lags by a few ms; on two busy cores one arrival in a few hundred came
    # 32 ms late). The Python recorder takes 2000 messages a second at 4x: beside other
    # tests it fell 0.3 s behind, so this test is marked quiet and runs alone
    # (scripts/test.sh); alone on a slow host its 99th percentile at 4x came to 52-55 ms of
    # wall time twice in about fifteen suites. A replay that ignored the recorded timing
    # would be seconds off.
    t0a = min(v[0][0] for v in orig.values())
    t0b = min(v[0][0] for v in again.values())
    dev = np.array([abs((tb - t0b) - (ta - t0a)) for topic in orig if topic != '/diagnostics'
                    for (ta, _, _), (tb, _, _) in zip(orig[topic], again[topic])])
    assert np.percentile(dev, 99) <= 75e6 * rate, f'{np.percentile(dev, 99) * 1e-6:.1f} ms'
    assert dev.max() <= 100e6 * rate, f'{dev.max() * 1e-6:.1f} ms'


def test_replay_reads_rosbags_written_sqlite3_and_mcap(tmp_path):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    raws = []
    for storage in (StoragePlugin.SQLITE3, StoragePlugin.MCAP):
        src = tmp_path / f'src_{storage.name.lower()}'
        with Writer(src, version=9, storage_plugin=storage) as w:
            c = w.add_connection('/odom', 'nav_msgs/msg/Odometry', typestore=ts)
            raws = []
            for i in range(20):
                m = Odometry()
                m.header.stamp.sec = i
                m.header.frame_id = 'odom'
                m.pose.pose.position.x = float(i)
                raw = serialize_message(m)
                raws.append(raw)
                w.write(c, (i + 1) * 50_000_000, raw)
        got = _replay_and_record(src, tmp_path, storage.name, 1.0)
        assert [raw for _, raw, _ in got['/odom']] == raws
        assert bagtool.check(tmp_path / storage.name / 'bag') == []


def test_report_reestimates_and_names_missing_topics(lockstep_bag, tmp_path):
    r = subprocess.run([B / 'btsmc-report', lockstep_bag, '--out', tmp_path / 'rep',
                        '--reestimate'], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / 'rep' / 'metrics.json').read_text())
    # Same gains over the same inputs: the recorded estimate, reproduced.
    assert max(m['reestimate']['proposed']['max_abs_vs_recorded']) < 1e-9, \
        bag_story(lockstep_bag)
    assert max(m['reestimate']['tlo']['max_abs_vs_recorded']) > 1e-6
    assert (tmp_path / 'rep' / 'reestimate.png').is_file()
    bag = tmp_path / 'odom_only'
    w = BagWriter(bag)
    w.add_topic('/odom', 'nav_msgs/msg/Odometry')
    w.close()
    r = subprocess.run([B / 'btsmc-report', bag], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert 'controller_state' in r.stderr and "'/odom'" in r.stderr


def test_writer_splits_by_duration_and_info_lists_topics(tmp_path):
    bag = tmp_path / 'split'
    w = BagWriter(bag, split_duration=1.0, chunk_size=1024)
    w.add_topic('/x', 'std_msgs/msg/Float64MultiArray')
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    raw = ts.serialize_cdr(ts.types['std_msgs/msg/Float64MultiArray'](
        layout=ts.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
        data=__import__('numpy').array([1.0, 2.0])), 'std_msgs/msg/Float64MultiArray')
    for i in range(35):
        w.write('/x', i * 100_000_000, raw)
    w.close()
    assert len(list(bag.glob('*.mcap'))) == 4
    assert bagtool.check(bag) == []
    assert len(read_bag(bag)['/x']) == 35
    assert len(mcap_messages(bag)['/x']) == 35
    text = bagtool.info(bag)
    assert '/x' in text and 'std_msgs/msg/Float64MultiArray' in text and ' 35 ' in text


def _package_bag(path, odom_type='nav_msgs/msg/Odometry', n=200):
    """Write a small bag with the two topics the report needs (odom, controller_state)."""
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    w = BagWriter(path, chunk_size=1024)
    w.add_topic('/odom', odom_type)
    w.add_topic('/controller_state', 'std_msgs/msg/Float64MultiArray')
    if odom_type == 'nav_msgs/msg/Odometry':
        odom = ts.serialize_cdr(ts.types['nav_msgs/msg/Odometry'](
            header=ts.types['std_msgs/msg/Header'](
                stamp=ts.types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id='odom'),
            child_frame_id='base_link',
            pose=ts.types['geometry_msgs/msg/PoseWithCovariance'](
                pose=ts.types['geometry_msgs/msg/Pose'](
                    position=ts.types['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
                    orientation=ts.types['geometry_msgs/msg/Quaternion'](
                        x=0.0, y=0.0, z=0.0, w=1.0)),
                covariance=__import__('numpy').zeros(36)),
            twist=ts.types['geometry_msgs/msg/TwistWithCovariance'](
                twist=ts.types['geometry_msgs/msg/Twist'](
                    linear=ts.types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
                    angular=ts.types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)),
                covariance=__import__('numpy').zeros(36))), 'nav_msgs/msg/Odometry')
    else:
        odom = ts.serialize_cdr(ts.types['std_msgs/msg/String'](data='not odometry'),
                                'std_msgs/msg/String')
    for i in range(n):
        w.write('/odom', (i + 1) * 10_000_000, odom)
    w.close()
    return path


def _damage(kind, tmp_path):
    bag = tmp_path / kind
    if kind == 'cut_in_half':
        _package_bag(bag)
        f = next(bag.glob('*.mcap'))
        data = f.read_bytes()
        f.write_bytes(data[:len(data) // 2])
    elif kind == 'random_bytes':
        _package_bag(bag)
        f = next(bag.glob('*.mcap'))
        f.write_bytes(__import__('os').urandom(f.stat().st_size))
    elif kind == 'no_metadata':
        bag.mkdir()
        (bag / 'notes.txt').write_text('not a bag')
    elif kind == 'no_package_topics':
        w = BagWriter(bag)
        w.add_topic('/chatter', 'std_msgs/msg/String')
        w.close()
    elif kind == 'unexpected_type':
        _package_bag(bag, odom_type='std_msgs/msg/String')
    return bag


BAD = {  # kind: what the one-line error must say
    'cut_in_half': 'btsmc-bag check --repair',
    'random_bytes': 'neither MCAP nor SQLite',
    'no_metadata': 'no metadata.yaml and no .mcap or .db3',
    'no_package_topics': 'no topic',
    'unexpected_type': 'has type std_msgs/msg/String, expected nav_msgs/msg/Odometry',
}


@pytest.mark.parametrize('kind', sorted(BAD))
def test_offline_tools_refuse_a_bad_bag_in_one_line(kind, tmp_path):
    bag = _damage(kind, tmp_path)
    r = subprocess.run([B / 'btsmc-report', bag, '--out', tmp_path / 'rep'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr
    assert BAD[kind] in r.stderr and str(bag) in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    r = subprocess.run([B / 'btsmc-bag', 'info', bag], capture_output=True, text=True,
                       timeout=60)
    if kind in ('no_package_topics', 'unexpected_type'):
        assert r.returncode == 0, r.stderr  # sound bags, only not the package's
    else:
        assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr
        assert BAD[kind] in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    if kind in ('no_package_topics', 'unexpected_type'):
        return
    r = subprocess.run([B / 'replay', '--ros-args', '-p', f'replay.bag:={bag}'],
                       env=ros_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'Traceback' not in r.stderr + r.stdout, r.stderr
    assert BAD[kind] in r.stderr, r.stderr


def test_a_cut_bag_repaired_then_reports(tmp_path):
    bag = _damage('cut_in_half', tmp_path)
    r = subprocess.run([B / 'btsmc-bag', 'check', '--repair', bag], capture_output=True,
                       text=True, timeout=60)
    assert 'repaired:' in r.stdout, r.stdout + r.stderr
    r = subprocess.run([B / 'btsmc-bag', 'info', bag], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    n = int(next(ln for ln in r.stdout.splitlines() if ln.startswith('/odom')).split()[-4])
    assert 0 < n < 200  # the first half kept, the cut chunk lost
