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


@pytest.fixture(autouse=True)
def _no_leftovers(request):
    """
    After a DDS test, nothing it started runs on: what does is ended, and the test fails.

    A node left running publishes on into a domain id that a later test may draw.
    """
    yield
    if request.node.get_closest_marker('dds'):
        from dds import end_leftovers
        left = end_leftovers(f'{os.getpid()}-')
        assert not left, f'left running after the test (now ended): {left}'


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


# Seconds a test takes alone on 2 cores (x86_64), by file for the tests that do not start
# DDS and by test for those that do: only to balance the shards that scripts/test.sh runs
# side by side (a wrong figure unbalances them, nothing more). Not listed: 3 s a file,
# 2 s a test.
COST = {
    'test_closed_loop.py': 62, 'test_identification.py': 39, 'test_lossy_odometry.py': 23,
    'test_path_reference.py': 20, 'test_rosbag2_bags.py': 17, 'test_bags.py': 14,
    'test_real_robot_law.py': 20, 'test_progress.py': 17, 'test_flake8.py': 7,
    'test_robustness.py': 7, 'test_observer.py': 6,
    # DDS tests that keep to the wall clock
    'test_the_bag_recipes_replay_at_4x_and_reprocess': 27,
    'test_sim_robot_faults_over_dds': 23,
    'test_l_shaped_plan_then_a_u_turn_with_a_goal_heading': 17,
    'test_the_path_recipe_reaches_its_goal': 16,
    'test_managed_controller_follows_the_lifecycle': 14,
    'test_viewer_serves_odometry_as_published': 14,
    'test_the_real_robot_recipes_drive_a_diff_drive_controller': 10,
    'test_real_robot_preset_holds_the_zoo_bound_over_dds': 9,
    'test_the_two_robot_recipe_runs_two_node_sets_side_by_side': 8,
    'test_identify_node_excites_sim_robot_and_writes_the_file': 5,
    'test_the_lifecycle_recipe_configures_and_activates': 5,
    'test_fuzzed_odometry_never_gives_a_bad_command': 5,
    'test_the_identify_recipe_writes_a_file_the_controller_runs_with': 12,
    'test_time_jump_back_and_odometry_return_restart_cleanly': 5,
    # DDS tests marked load_free
    'test_demo_runs_the_paper_scenario_through_the_node_set': 27,
    'test_four_robots_in_four_namespaces_do_not_cross_talk': 17,
    'test_killed_recorder_leaves_a_bag_that_repair_restores': 11,
    'test_lockstep_is_deterministic_to_the_last_bit': 11,
    'test_replay_delivers_every_message': 7,
    'test_lockstep_waits_for_the_recorder_to_match_every_awaited_publisher': 8,
    'test_replay_leaves_service_events_out_by_default': 5,
    # quiet
    'test_a_plan_replaced_half_way_then_an_empty_plan': 17,
    'test_diff_drive_example_on_a_twiststamped_robot': 17,
    'test_controller_alone_against_a_plain_odom_robot_and_odom_timeout': 13,
    'test_replay_round_trip_same_bytes_same_order': 8,
}


def group_of(item):
    """Return the group a test belongs to (test/dds.py GROUPS): what it may run beside."""
    if item.get_closest_marker('quiet'):
        return 'quiet'
    if not item.get_closest_marker('dds'):
        return 'cpu'
    return 'lockstep' if item.get_closest_marker('load_free') else 'clock'


def _unit(item):
    """
    Return what goes to one shard whole, and its cost in seconds.

    A file, for tests that do not start DDS (costed by file); the test alone otherwise,
    but within its file where it takes a module-scoped fixture (each shard would build it
    again).
    """
    name = item.path.name
    if group_of(item) == 'cpu':
        return name, COST.get(name, 3)
    defs = getattr(getattr(item, '_fixtureinfo', None), 'name2fixturedefs', {})
    shared = any(d[-1].scope == 'module' for d in defs.values() if d)
    return (name if shared else item.nodeid), COST.get(item.originalname, 2)


def shard_of(items, n):
    """
    Return {item: shard} for n shards of these items (one group).

    Units (_unit) the costliest first, each to the least loaded shard.
    """
    units = {it: _unit(it) for it in items}
    cost = {}
    for it, (key, c) in units.items():
        # COST gives a cpu file's seconds whole; tests kept with their file add up.
        cost[key] = c if group_of(it) == 'cpu' else cost.get(key, 0) + c
    load, where = [0.0] * n, {}
    for key in sorted(cost, key=lambda u: (-cost[u], u)):
        k = load.index(min(load))
        where[key] = k
        load[k] += cost[key]
    return {it: where[key] for it, (key, _) in units.items()}


def _keep_this_shard(config, items):
    """Keep this shard's tests only (BTSMC_TEST_SHARD=group:k/n, test/dds.py)."""
    from dds import shard
    group, k, n = shard()
    if group is None:
        return  # unsharded: everything
    mine = [it for it in items if group_of(it) == group]
    where = shard_of(mine, n)
    keep = [it for it in mine if where[it] == k]
    kept = set(keep)
    drop = [it for it in items if it not in kept]
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
