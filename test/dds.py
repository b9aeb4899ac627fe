"""
Helpers for tests that start ROS 2 processes over DDS.

Each use gets a ROS_DOMAIN_ID of its own and discovery limited to localhost; every child
is started in its own session, and ended by its process id (SIGINT, then SIGKILL).
"""

import contextlib
import itertools
import os
from pathlib import Path
import signal
import subprocess
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / '.venv'
_counter = itertools.count()


GROUPS = ('clock', 'lockstep', 'cpu', 'quiet')


def shard():
    """
    Return (group, k, n): this pytest run is shard k of n of one group of tests.

    BTSMC_TEST_SHARD=group:k/n (scripts/test.sh, test/conftest.py); unset gives
    (None, 0, 1): every test. Raises ValueError for a group not in GROUPS or
    anything but 0 <= k < n <= 4.
    """
    text = os.environ.get('BTSMC_TEST_SHARD')
    if not text:
        return None, 0, 1
    group, _, part = text.partition(':')
    try:
        k, n = (int(v) for v in part.split('/'))
    except ValueError:
        k = n = -1
    if group not in GROUPS or not 0 <= k < n <= 4:
        raise ValueError(f'BTSMC_TEST_SHARD={text!r}: expected group:k/n with group one '
                         f'of {GROUPS} and 0 <= k < n <= 4 (e.g. clock:0/2)')
    return group, k, n


def _processes():
    """Yield (pid, environment entries, command line bytes) of each process this user can read."""
    me = os.getpid()
    for d in Path('/proc').iterdir():
        if not d.name.isdigit() or int(d.name) == me:
            continue
        try:
            env = (d / 'environ').read_bytes()
            cmd = (d / 'cmdline').read_bytes()
        except OSError:  # gone, or another user's
            continue
        yield int(d.name), env.split(b'\0'), cmd


def domain_ids_in_use():
    """
    Return the ROS_DOMAIN_IDs in the environment of the processes this user can read.

    /proc/PID/environ holds what a process started with: a node left over by an earlier
    test, or one of a second suite running beside this one, keeps its id there.
    """
    key = b'ROS_DOMAIN_ID='
    return {item[len(key):].decode(errors='replace')
            for _, env, _ in _processes() for item in env if item.startswith(key)}


def ros_env(**extra):
    """
    Environment for child processes: own domain, localhost discovery, venv on PATH.

    The domain id is one no running process has (domain_ids_in_use): a test that
    shared one with a leftover node read that node's odometry as its own. Every child
    also carries BTSMC_TEST_TOKEN, unique to this call, so that what it leaves running
    can be found (leftovers).
    """
    env = dict(os.environ)
    # Shards run side by side (test/conftest.py): each draws from its own 12 ids, one
    # slot per group and shard (4 x 4 slots: ids 1-192; Fast DDS takes up to 232).
    group, k, n = shard()
    slot = 0 if group is None else GROUPS.index(group) * 4 + k
    width = 200 if group is None else 12
    start = os.getpid() * 7 + next(_counter)
    used = domain_ids_in_use()
    ids = [str(1 + slot * width + (start + i) % width) for i in range(width)]
    free = [i for i in ids if i not in used]
    assert free, f'every ROS domain id of this shard ({ids[0]}-{ids[-1]}) is in use'
    env['ROS_DOMAIN_ID'] = free[0]
    env['BTSMC_TEST_TOKEN'] = f'{os.getpid()}-{next(_counter)}'
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['PATH'] = f'{VENV / "bin"}:{env["PATH"]}'
    env['AMENT_PREFIX_PATH'] = str(VENV)
    env['PYTHONUNBUFFERED'] = '1'
    env.update({k: str(v) for k, v in extra.items()})
    return env


def leftovers(prefix):
    """
    Return {pid: command line} of the live processes whose BTSMC_TEST_TOKEN starts with prefix.

    A grandchild outlives its parent when a script is killed (subprocess.run's time-out
    kills the shell, not the nodes it started): it would go on publishing on its domain.
    """
    key = b'BTSMC_TEST_TOKEN=' + prefix.encode()
    return {pid: cmd.replace(b'\0', b' ').decode(errors='replace')[:200]
            for pid, env, cmd in _processes() if any(i.startswith(key) for i in env)}


def end_leftovers(prefix, grace=5.0):
    """
    End what leftovers(prefix) finds: a grace to exit alone, SIGINT, then SIGKILL.

    Return {pid: command line} of those that were still running after the grace.
    """
    if wait_for(lambda: not leftovers(prefix), grace):
        return {}
    found = leftovers(prefix)
    for sig in (signal.SIGINT, signal.SIGKILL):
        for pid in leftovers(prefix):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        if wait_for(lambda: not leftovers(prefix), 5.0):
            break
    return found


class Procs:
    """Child processes started by this test, each ended by its pid."""

    def __init__(self, env, logdir):
        self.env = env
        self.logdir = Path(logdir)
        self.logdir.mkdir(parents=True, exist_ok=True)
        self.children = []

    def start(self, name, *cmd):
        log = open(self.logdir / f'{name}.log', 'w')
        p = subprocess.Popen([str(c) for c in cmd], env=self.env, stdout=log,
                             stderr=subprocess.STDOUT, start_new_session=True)
        self.children.append((name, p, log))
        return p

    @staticmethod
    def _kill(p):
        """SIGKILL the child and its session: a script killed mid-way leaves no orphans."""
        p.kill()
        p.wait(5)
        try:
            os.killpg(p.pid, signal.SIGKILL)  # its own session (start_new_session)
        except ProcessLookupError:
            pass

    def stop(self, p, timeout=10.0):
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                self._kill(p)
        return p.returncode

    def stop_all(self):
        for _, p, _ in self.children:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for _, p, log in self.children:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self._kill(p)
            log.close()
        left = [n for n, p, _ in self.children if p.poll() is None]
        assert not left, f'processes left behind: {left}'

    def log(self, name):
        return (self.logdir / f'{name}.log').read_text()


def write_params_file(path, flat):
    """Write the flat {dotted name: value} as a ROS 2 params file for every node; return path."""
    import yaml
    tree = {}
    for k, v in flat.items():
        node = tree
        *head, last = k.split('.')
        for h in head:
            node = node.setdefault(h, {})
        node[last] = v
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': tree}}))
    return path


def read_bag(path):
    """Return {topic: [(log_time_ns, raw bytes, message)]} read with rosbags."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    out = {}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        for c, t, raw in rd.messages():
            out.setdefault(c.topic, []).append((t, bytes(raw), rd.deserialize(raw, c.msgtype)))
    return out


def bag_story(path):
    """
    Say what a bag holds, for a failed assertion.

    Per topic the count and, for stamped messages, the distinct stamps, the first and
    last and the widest gap (s). A recorder that lost samples under load shows where: at
    the start (late discovery), at the end (shutdown) or spread out (a queue overflowed).
    """
    from btsmc_ros.nodes.convert import stamp_ns
    lines = []
    for topic, msgs in sorted(read_bag(path).items()):
        line = f'{topic}: {len(msgs)}'
        if hasattr(msgs[0][2], 'header'):
            t = np.array(sorted({stamp_ns(m.header.stamp) for _, _, m in msgs})) * 1e-9
            gap = np.diff(t)
            where = f' at {t[int(np.argmax(gap))]:.2f} s' if gap.size else ''
            line += (f', {t.size} stamps {t[0]:.2f}-{t[-1]:.2f} s, widest gap '
                     f'{gap.max() if gap.size else 0.0:.3f} s{where}')
        lines.append(line)
    return '\n'.join(lines)


def wait_for(predicate, timeout, period=0.1):
    """Poll predicate until it is true or timeout (s) passes; return its last value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = predicate()
        if v:
            return v
        time.sleep(period)
    return predicate()


@contextlib.contextmanager
def rclpy_context(env=None):
    """Yield an rclpy context of the test process on env's domain (default: one of its own)."""
    import rclpy
    env = ros_env() if env is None else env
    keys = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')
    saved = {k: os.environ.get(k) for k in keys}
    os.environ.update({'ROS_DOMAIN_ID': env['ROS_DOMAIN_ID'],
                       'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class RosClient:
    """An rclpy node inside the test process, on the children's domain (own context)."""

    def __init__(self, env, name='test_client'):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self._context = rclpy_context(env)
        self.ctx = self._context.__enter__()
        self.node = rclpy.create_node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def call(self, client, request, timeout=10.0, tries=1):
        """
        Call a service and return its response (None if it did not answer in time).

        tries > 1 asks again after each time-out: only for a request that may be repeated
        (a query), since a loaded machine's middleware has lost one now and then.
        """
        for _ in range(tries):
            fut = client.call_async(request)
            self.ex.spin_until_future_complete(fut, timeout_sec=timeout)
            if fut.done():
                return fut.result()
            client.remove_pending_request(fut)
        return None

    def close(self):
        self.node.destroy_node()
        self._context.__exit__(None, None, None)


NODE_NAMES = ('sim_robot', 'reference', 'observer', 'controller', 'recorder', 'replay', 'node_set')


def proc_table(pgid):
    """Return {pid: (node name, cpu seconds, rss MB)} of the package's nodes in a group."""
    out = {}
    tick = os.sysconf('SC_CLK_TCK')
    page = os.sysconf('SC_PAGE_SIZE')
    for d in Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / 'stat').read_text()
            cmd = (d / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        rest = stat.rsplit(')', 1)[1].split()
        if int(rest[2]) != pgid:
            continue
        name = Path(cmd[1].decode()).name if len(cmd) > 1 and cmd[1] else ''
        if name in NODE_NAMES:
            out[int(d.name)] = (name, (int(rest[11]) + int(rest[12])) / tick,
                                int(rest[21]) * page / 2**20)
    return out


def cpu_seconds(pid):
    """Return the user + system CPU seconds of a process, from /proc."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
