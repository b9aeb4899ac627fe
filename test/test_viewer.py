"""The live view: a real Foxglove WebSocket client against the viewer while the node set runs."""

import json
import math
import signal
import socket
import struct
import subprocess
import time

from dds import read_bag, ROOT, ros_env
import pytest

websockets_sync = pytest.importorskip('websockets.sync.client')
websockets_exceptions = pytest.importorskip('websockets.exceptions')
pytest.importorskip('foxglove')


# The SDK's server speaks foxglove.sdk.v1, the Foxglove WebSocket protocol's current name
# (foxglove.websocket.v1 before it); the framing is the same.
PROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
DURATION = 20  # s: the longest the served-odometry run may take


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def connect(port, timeout=30.0):
    end = time.monotonic() + timeout
    while True:
        try:
            return websockets_sync.connect(f'ws://127.0.0.1:{port}',
                                           subprotocols=PROTOCOLS,
                                           open_timeout=2.0, max_size=None)
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


def test_viewer_serves_odometry_as_published(tmp_path):
    from nav_msgs.msg import Odometry, Path
    from btsmc_ros.bags.writer import typestore
    from rclpy.serialization import deserialize_message
    port = free_port()
    params = tmp_path / 'view.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    viewer: {{port: {port}}}\n')
    bag = tmp_path / 'bag'
    # Up to 20 s of run, stopped (as Ctrl-C would) once enough is served: how late the
    # nodes start under the suite's load does not decide what the viewer sees (a fixed
    # 7 or 10 s run once ended before any reference was served).
    run = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--mode', 'realtime',
                            '--duration', str(DURATION), '--view', '--params', str(params),
                            '--record', str(bag), '--logs', str(tmp_path / 'logs')], env=ros_env(),
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                           start_new_session=True)
    got, channels, server, ops = [], {}, None, []
    ref_path, tfs = None, []
    stopped = False
    t_start = time.monotonic()
    try:
        with connect(port) as ws:
            assert ws.subprotocol == 'foxglove.sdk.v1'
            end = time.monotonic() + 30.0
            sub = None
            seen = None
            # Until the run ends (its server closes): the recorder may match late, and
            # what is served from its first sample on is compared with the bag below.
            while time.monotonic() < end:
                if (not stopped and ref_path is not None and len(ref_path.poses) >= 50
                        and len(got) >= 200 and len(tfs) >= 200):
                    run.send_signal(signal.SIGINT)  # to nodes.sh, which stops its nodes
                    stopped = True
                    ops.append((round(time.monotonic() - t_start, 2), 'stopped'))
                # Subscribe a moment after the advertisement: a subscription that arrives
                # with it can reach the SDK's server before the channel does ("attempted to
                # subscribe to unknown channel"), as a client clicking in the app never does.
                if sub is None and seen is not None and time.monotonic() - seen > 0.5:
                    sub = 7
                    ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': sub, 'channelId': channels['/odom']['id']},
                        {'id': 8, 'channelId': channels['/viewer/reference']['id']},
                        {'id': 9, 'channelId': channels['/viewer/tf']['id']}]}))
                try:
                    frame = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                except websockets_exceptions.ConnectionClosed:
                    ops.append((round(time.monotonic() - t_start, 2), 'closed', len(got),
                                len(tfs), ref_path and len(ref_path.poses)))
                    break  # the run ended
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    ops.append((round(time.monotonic() - t_start, 2), msg['op'],
                                [c['topic'] for c in msg.get('channels', [])][:3],
                                msg.get('message')))
                    if msg['op'] == 'serverInfo':
                        server = msg
                    elif msg['op'] == 'advertise':
                        channels.update({c['topic']: c for c in msg['channels']})
                        if seen is None and '/odom' in channels:
                            seen = time.monotonic()
                elif frame[0] == 0x01:  # messageData: subscription id, log time, payload
                    sid, _ = struct.unpack_from('<IQ', frame, 1)
                    assert sid in (sub, 8, 9)
                    if sid == 8:
                        ref_path = deserialize_message(frame[13:], Path)
                    elif sid == 9:
                        tfs.append(typestore().deserialize_cdr(frame[13:],
                                                               'tf2_msgs/msg/TFMessage'))
                    else:
                        got.append(deserialize_message(frame[13:], Odometry))
    finally:
        _, err = run.communicate(timeout=120)
    (tmp_path / 'ops.json').write_text(json.dumps(ops))
    assert run.returncode == (130 if stopped else 0), err[-2000:]
    assert server is not None and server['name'] == 'btsmc_ros'
    odom = channels['/odom']
    assert (odom['encoding'], odom['schemaName'], odom['schemaEncoding']) == (
        'cdr', 'nav_msgs/msg/Odometry', 'ros2msg')
    assert '/viewer/trajectory' in channels and '/controller_state' in channels
    # The reference the controller tracked, from controller_state (wherever it runs).
    assert ref_path is not None and len(ref_path.poses) >= 5, ops[-5:]
    assert ref_path.header.frame_id == 'odom'
    xy = [(p.pose.position.x, p.pose.position.y) for p in ref_path.poses]
    # On the paper's curve (nodes.sh's default reference, x_d = t) within the run, to
    # within what carrying a late reference sample forward along its velocity leaves
    # (convert.reference_sample), |y''| h^2 / 2 with |y''| <= 0.25 1/m: 1.2 mm seen under
    # the suite's load (h about 0.1 s); 2 cm allows 0.4 s.
    off = [(x, y) for x, y in xy
           if not (-1e-9 <= x <= DURATION + 0.5
                   and abs(y - (math.sin(0.5 * x) + 0.5 * x + 1.0)) < 0.02)]
    assert len(set(xy)) >= 5 and not off, (len(xy), off[:10])
    # odom -> base_link for the 3D panel, at the odometry's stamps and poses.
    assert channels['/viewer/tf']['schemaName'] == 'tf2_msgs/msg/TFMessage'
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in got}
    matched = 0
    for tf in tfs:
        (tr,) = tf.transforms
        assert (tr.header.frame_id, tr.child_frame_id) == ('odom', 'base_link')
        m = by_stamp.get((tr.header.stamp.sec, tr.header.stamp.nanosec))
        if m is not None:
            matched += 1
            assert (tr.transform.translation.x, tr.transform.rotation.z) == (
                m.pose.pose.position.x, m.pose.pose.orientation.z)
    assert matched >= 20, (len(tfs), matched)
    assert len(got) >= 100, ops
    # The bytes served decode to the odometry that was published, as the recorder got it.
    # (In real time sim_robot does not wait for the recorder: the viewer may see the very
    # first samples before the recorder has matched; from the recorder's first on, every
    # sample served must be in the bag; a run stopped early may serve its last few samples
    # after the recorder has closed, so up to the recorder's last.)
    recorded = {(m.header.stamp.sec, m.header.stamp.nanosec): m
                for _, _, m in read_bag(bag)['/odom']}
    first, last = min(recorded), max(recorded)
    after = [m for m in got if first <= (m.header.stamp.sec, m.header.stamp.nanosec) <= last]
    assert len(after) >= 50
    for m in after:
        r = recorded[(m.header.stamp.sec, m.header.stamp.nanosec)]
        assert m.header.frame_id == r.header.frame_id == 'odom'
        assert m.child_frame_id == r.child_frame_id
        assert (m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x) == (
            r.pose.pose.position.x, r.pose.pose.position.y, r.twist.twist.linear.x)
