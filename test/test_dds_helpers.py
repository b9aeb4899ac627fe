"""The DDS tests' own helpers (test/dds.py): domain ids no process holds, no leftovers."""

import os
import subprocess
import time

import dds


def _sleeper(env_extra, detach=True):
    """Start a shell that leaves a `sleep` running (detached) and exits; return the shell."""
    env = {**os.environ, **env_extra}
    cmd = 'sleep 60 & exit 0' if detach else 'exec sleep 60'
    return subprocess.Popen(['bash', '-c', cmd], env=env, start_new_session=True)


def test_a_domain_id_held_by_a_running_process_is_seen():
    p = _sleeper({'ROS_DOMAIN_ID': '231'}, detach=False)
    try:
        assert dds.wait_for(lambda: '231' in dds.domain_ids_in_use(), 5.0)
    finally:
        p.kill()
        p.wait()


def test_the_domain_id_drawn_is_one_no_process_holds(monkeypatch):
    monkeypatch.delenv('BTSMC_TEST_SHARD', raising=False)
    every = {str(i) for i in range(1, 201)}
    monkeypatch.setattr(dds, 'domain_ids_in_use', lambda: every - {'77'})
    assert [dds.ros_env()['ROS_DOMAIN_ID'] for _ in range(3)] == ['77'] * 3
    monkeypatch.setattr(dds, 'domain_ids_in_use', lambda: every)
    try:
        dds.ros_env()
    except AssertionError as e:
        assert 'in use' in str(e)
    else:
        raise AssertionError('no free domain id, yet one was drawn')


def test_what_a_script_leaves_running_is_found_and_ended():
    token = f'helpers{os.getpid()}-{time.monotonic_ns()}'
    sh = _sleeper({'BTSMC_TEST_TOKEN': token})
    assert sh.wait(5) == 0
    left = dds.leftovers(token)
    assert len(left) == 1, left  # the sleep (its command line may still read bash's)
    # A background job of a script ignores SIGINT: ended by SIGKILL after 5 s.
    assert dds.end_leftovers(token, grace=0.2).keys() == left.keys()
    assert dds.leftovers(token) == {}
    # Nothing left: nothing reported, at once.
    t0 = time.monotonic()
    assert dds.end_leftovers(token) == {} and time.monotonic() - t0 < 1.0
