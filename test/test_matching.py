"""Stamp matching of odometry samples with estimates and references (core, no DDS)."""

from btsmc_ros.core.matching import SampleMatcher, StampStore

MS = 1_000_000  # ns


def test_nothing_needed_every_sample_goes_at_once():
    m = SampleMatcher(wait=0.05)
    assert m.odometry(10 * MS, 'q10', 0) == [(10 * MS, 'q10', None, None)]
    assert not m.waiting


def test_a_sample_waits_for_the_estimate_of_its_stamp():
    m = SampleMatcher(wait=0.05)
    m.need_estimate = True
    assert m.odometry(10 * MS, 'q10', 0) == [] and m.waiting and m.is_held(10 * MS)
    assert m.estimate(9 * MS, 'f9') == []  # another stamp: still waiting
    assert m.estimate(10 * MS, 'f10') == [(10 * MS, 'q10', 'f10', None)]
    assert not m.waiting


def test_an_input_that_came_first_is_used_at_once():
    m = SampleMatcher(wait=0.05)
    m.need_estimate = m.need_reference = True
    m.estimate(20 * MS, 'f20')
    m.reference(20 * MS, 'r20')
    assert m.odometry(20 * MS, 'q20', 0) == [(20 * MS, 'q20', 'f20', 'r20')]


def test_a_newer_sample_releases_the_held_one_with_the_latest_inputs():
    m = SampleMatcher(wait=0.05)
    m.need_reference = True
    m.reference(5 * MS, 'r5')
    assert m.odometry(10 * MS, 'q10', 0) == []
    ready = m.odometry(20 * MS, 'q20', 1 * MS)
    assert ready == [(10 * MS, 'q10', None, 'r5')]  # latest reference, not its own
    assert m.is_held(20 * MS) and not m.is_held(10 * MS)


def test_overdue_only_after_the_wait_and_once_an_input_has_come():
    m = SampleMatcher(wait=0.05)
    m.need_estimate = True
    m.odometry(10 * MS, 'q10', 0)
    assert m.poll(500 * MS) == []  # no estimate ever: nothing to fall back on
    m.estimate(3 * MS, 'f3')
    assert m.poll(40 * MS) == []  # held 40 ms < 50 ms
    assert m.poll(50 * MS) == [(10 * MS, 'q10', 'f3', None)]
    assert m.poll(60 * MS) == []


def test_clear_drops_held_and_stored_and_the_latest_on_a_time_restart():
    m = SampleMatcher(wait=0.05)
    m.need_estimate = True
    m.estimate(10 * MS, 'f10')
    m.odometry(11 * MS, 'q11', 0)
    m.clear()
    assert not m.waiting and 10 * MS not in m.estimates and m.estimates.latest == 'f10'
    m.clear(forget_latest=True)
    assert m.estimates.latest is None


def test_store_keeps_the_newest_and_falls_back_on_the_latest():
    s = StampStore(keep=3)
    for k in range(5):
        s.add(k, f'v{k}')
    assert sorted(s.values) == [2, 3, 4]
    assert s.take(3) == 'v3' and 3 not in s
    assert s.take(99) == 'v4'  # never came: the latest
    assert s.take(98, default='held') == 'held'  # or what the caller holds instead
