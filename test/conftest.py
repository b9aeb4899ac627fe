"""Shared fixtures; the linters run from the package root as on a ROS 2 build farm."""

import os
from pathlib import Path
import signal

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config):
    """
    Take SIGINT back if it came ignored.

    A suite started in the background (`nohup ... &`, a CI runner) inherits SIGINT
    ignored, and so would every child: a script stopped with Ctrl-C's signal would then
    not stop, and each Procs.stop would wait its time-out before SIGKILL.
    """
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(autouse=True)
def _at_package_root(request):
    """Run linter tests from the package root, where ament_flake8/pep257 look."""
    if request.node.get_closest_marker('linter'):
        old = os.getcwd()
        os.chdir(ROOT)
        yield
        os.chdir(old)
    else:
        yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the item, for fixtures that report a failure."""
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f'rep_{rep.when}', rep)


@pytest.fixture
def procs(tmp_path, request):
    """
    Child processes of one DDS test, each ended by its pid (test/dds.py).

    When the test fails, the end of each child's log is printed with the failure: the
    temporary folder that holds the logs does not outlive a CI run.
    """
    from dds import Procs, ros_env
    p = Procs(ros_env(), tmp_path / 'logs')
    yield p
    p.stop_all()
    rep = getattr(request.node, 'rep_call', None)
    if rep is not None and rep.failed:
        for name, child, _ in p.children:
            tail = p.log(name).splitlines()[-40:]
            print(f'--- {name} (pid {child.pid}, exit {child.returncode}), last '
                  f'{len(tail)} lines of its log:')
            print('\n'.join(tail))


# What starts ROS 2 processes over DDS: these fixtures, or these words in a test's body.
DDS_FIXTURES = {'procs', 'lockstep_bag', 'live_controller'}
DDS_WORDS = ('ros_env(', 'Procs(', 'nodes.sh', 'demo.sh', 'rclpy.init(', 'rclpy_context(')


def pytest_collection_modifyitems(config, items):
    """
    Mark every test that starts DDS `dds`, so that `-m "not dds"` runs none of them.

    Then keep this shard's part (scripts/test.sh runs shards side by side).
    """
    import inspect
    for item in items:
        fn = getattr(item, 'function', None)
        try:
            body = inspect.getsource(fn) if fn is not None else ''
        except (OSError, TypeError):
            body = ''
        if DDS_FIXTURES & set(getattr(item, 'fixturenames', ())) or any(
                w in body for w in DDS_WORDS):
            item.add_marker(pytest.mark.dds)
    _keep_this_shard(config, items)


# Seconds the files' tests that do not start DDS take alone on 2 cores (x86_64): only to
# balance the shards that scripts/test.sh runs side by side (a wrong figure unbalances
# them, nothing more). Files not listed count 3 s.
COST = {
    'test_closed_loop.py': 62, 'test_identification.py': 39, 'test_lossy_odometry.py': 23,
    'test_path_reference.py': 20, 'test_rosbag2_bags.py': 17, 'test_bags.py': 14,
    'test_real_robot_law.py': 13, 'test_progress.py': 17, 'test_flake8.py': 7,
    'test_robustness.py': 7, 'test_observer.py': 6,
}


def shard_of(items, n):
    """
    Return {item: shard} for n shards.

    DDS tests: those marked load_free in the last shard, the others in the first (the
    last runs at a lower priority: what must keep to the wall clock is not starved by
    lockstep runs). The others: by file, the costliest first to the least loaded shard.
    """
    out, load, where = {}, [0.0] * n, {}
    files = sorted({it.path.name for it in items if not it.get_closest_marker('dds')},
                   key=lambda f: (-COST.get(f, 3), f))
    for f in files:
        k = load.index(min(load))
        where[f] = k
        load[k] += COST.get(f, 3)
    for it in items:
        if it.get_closest_marker('dds'):
            out[it] = n - 1 if it.get_closest_marker('load_free') else 0
        else:
            out[it] = where[it.path.name]
    return out


def _keep_this_shard(config, items):
    """Keep this shard's tests only (BTSMC_TEST_SHARD=k/n or quiet, test/dds.py)."""
    from dds import shard
    k, n = shard()
    if (k, n) == (0, 1):
        return  # unsharded: everything
    if k < 0:
        where = {it: -1 if it.get_closest_marker('quiet') else None for it in items}
    else:
        where = {it: None if it.get_closest_marker('quiet') else s
                 for it, s in shard_of(items, n).items()}
    keep = [it for it in items if where[it] == k]
    drop = [it for it in items if where[it] != k]
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
