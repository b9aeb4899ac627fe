"""
Bags that rosbag2 itself recorded: read, checked and replayed by the package's tools.

The bags are rosbag2's own test bags (Apache-2.0; metadata versions 4 to 8, MCAP and
sqlite3, split files, service events, types outside common_interfaces). They are not
shipped with this repository: the tests run when ROSBAG2_TEST_BAGS names their folder (or
it sits beside the checkout as shared/rosbag2-bags), and are skipped, saying so, otherwise.
Every count is checked against what the mcap library or sqlite3 read from the files
directly, not against this package's reader.
"""

import json
import os
from pathlib import Path
import sqlite3
import subprocess
import sys
import time

from btsmc_ros.bags.reader import open_bag
from dds import Procs, ROOT, ros_env, VENV, wait_for
from mcap.reader import make_reader
import pytest

B = VENV / 'bin'
BAGS = Path(os.environ.get('ROSBAG2_TEST_BAGS', ROOT.parent / 'shared' / 'rosbag2-bags'))
pytestmark = pytest.mark.skipif(
    not BAGS.is_dir(), reason=f'no rosbag2-written bags at {BAGS} (set ROSBAG2_TEST_BAGS)')


def _folders():
    if not BAGS.is_dir():
        return []
    return sorted(p for p in BAGS.glob('*/*') if (p / 'metadata.yaml').is_file())


def _bare_files():
    if not BAGS.is_dir():
        return []
    return sorted(list(BAGS.glob('*/*/*.mcap')) + list(BAGS.glob('*/*/*.db3')))


def direct_counts(path):
    """Messages per topic, read straight from the files by the mcap library or sqlite3."""
    path = Path(path)
    files = sorted(path.glob('*.mcap')) + sorted(path.glob('*.db3')) if path.is_dir() \
        else [path]
    counts = {}
    for f in files:
        if f.suffix == '.mcap':
            with open(f, 'rb') as fh:
                for _, channel, _ in make_reader(fh).iter_messages():
                    counts[channel.topic] = counts.get(channel.topic, 0) + 1
        else:
            con = sqlite3.connect(f)
            for name, n in con.execute('SELECT t.name, COUNT(m.id) FROM topics t JOIN messages '
                                       'm ON m.topic_id = t.id GROUP BY t.id'):
                counts[name] = counts.get(name, 0) + n
            con.close()
    return counts


def _name(p):
    return str(p.relative_to(BAGS))


@pytest.mark.parametrize('bag', _folders() + _bare_files(), ids=_name)
def test_reader_counts_equal_the_files(bag):
    rd = open_bag(bag)
    want = direct_counts(bag)
    assert want, 'the files hold messages'
    assert {n: t.count for n, t in rd.topics.items() if t.count} == want
    read = {}
    last = None
    for t, name, raw in rd.messages():
        read[name] = read.get(name, 0) + 1
        assert isinstance(raw, bytes) and raw
        assert last is None or t >= last  # time order across split files
        last = t
    assert read == want


@pytest.mark.parametrize('bag', _folders() + _bare_files(), ids=_name)
def test_info_and_check_answer_without_traceback(bag):
    want = direct_counts(bag)
    r = subprocess.run([B / 'btsmc-bag', 'info', bag], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    for topic, n in want.items():
        line = next(ln for ln in r.stdout.splitlines() if ln.split()[:1] == [topic])
        assert int(line.split()[-4]) == n, line
    r = subprocess.run([B / 'btsmc-bag', 'check', bag], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode in (0, 1) and 'Traceback' not in r.stderr, r.stderr
    # Types outside common_interfaces are notes, never mismatches.
    assert 'is not a ROS 2 Jazzy type' not in r.stdout
    assert 'MISMATCH: bag: missing' not in r.stdout


def test_check_tells_metadata_versions_apart():
    """Each bag is checked against its own version's layout: every one passes, notes aside."""
    assert _folders()
    for bag in _folders():
        r = subprocess.run([B / 'btsmc-bag', 'check', bag], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0 and 'MISMATCH' not in r.stdout, r.stdout
    wbag = BAGS / 'mcap' / 'wbag'
    if wbag.is_dir():
        # rosbag2's split test bag: its metadata's time range is not the files' (a note).
        r = subprocess.run([B / 'btsmc-bag', 'check', wbag], capture_output=True, text=True,
                           timeout=60)
        assert 'NOTE: time range' in r.stdout


def _replay(bag, tmp_path, extra=()):
    """Replay the bag to a raw subscriber of all its topics; return (digests, replay log)."""
    rd = open_bag(bag)
    pairs = [f'{n}={t.msgtype}' for n, t in rd.topics.items()]
    procs = Procs(ros_env(), tmp_path / 'logs')
    out = tmp_path / 'got.json'
    try:
        sub = procs.start('counter', sys.executable, ROOT / 'test' / 'raw_counter.py', out,
                          *pairs)
        assert wait_for(lambda: 'subscribed' in procs.log('counter'), 30), procs.log('counter')
        rep = procs.start('replay', B / 'replay', '--ros-args', '-p', f'replay.bag:={bag}',
                          '-p', 'replay.wait_subscribers:=1', '-p', 'replay.wait_timeout:=20.0',
                          '-p', 'replay.clock:=false', *extra)
        rep.wait(120)
        assert rep.returncode == 0, procs.log('replay')
        time.sleep(1.0)
        procs.stop(sub)
    finally:
        procs.stop_all()
    return json.loads(out.read_text()), procs.log('replay')


@pytest.mark.load_free
@pytest.mark.dds
@pytest.mark.parametrize('bag', _folders(), ids=_name)
def test_replay_delivers_every_message(bag, tmp_path):
    from btsmc_ros.nodes.msg_types import message_class
    from rclpy.serialization import deserialize_message
    rd = open_bag(bag)
    services = [n for n, t in rd.topics.items() if t.service_event and t.count]
    got, log = _replay(bag, tmp_path, ('-p', 'replay.service_events:=true'))
    want = {}
    for _, name, raw in rd.messages():
        want.setdefault(name, []).append(raw)
    for name, raws in want.items():
        cls = message_class(rd.topics[name].msgtype)
        # The same messages in the same order within each topic. Compared decoded: the
        # middleware does not carry CDR padding bytes after odd-length strings verbatim.
        mine = [deserialize_message(bytes.fromhex(h), cls) for h in got.get(name, [])]
        if name == '/rosout':  # the live nodes' own log lines arrive there as well
            mine = [m for m in mine if m.name not in ('replay', 'raw_counter')]
        assert mine == [deserialize_message(r, cls) for r in raws], (
            name, f'{len(mine)} of {len(raws)} arrived', log[-1500:])
    assert services or 'service' not in bag.name


@pytest.mark.load_free
@pytest.mark.dds
def test_replay_leaves_service_events_out_by_default(tmp_path):
    bag = BAGS / 'mcap' / 'bag_with_topics_and_service_events'
    if not bag.is_dir():
        pytest.skip(f'{bag} absent')
    got, log = _replay(bag, tmp_path)
    assert got['/test_topic1'] and got['/test_topic2']
    assert not got['/test_service1/_service_event']
    assert 'replay.service_events:=true plays them' in log
