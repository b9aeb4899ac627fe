"""A shortened soak of the node set (the full one: bench/node_set.py --duration 1800)."""

import subprocess
import time

from dds import proc_table, read_bag, ROOT, ros_env
import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.dds


def test_sixty_simulated_seconds_hold_memory_period_and_deadlines(tmp_path):
    out = tmp_path / 'soak'
    p = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--mode', 'lockstep',
                          '--duration', '60', '--record', str(out / 'bag'), '--logs',
                          str(out / 'logs')], env=ros_env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    rss = {}
    while p.poll() is None:
        for _, (name, _, mb) in proc_table(p.pid).items():
            rss.setdefault(name, []).append(mb)
        time.sleep(0.5)
    assert p.returncode == 0
    assert set(rss) == {'sim_robot', 'reference', 'observer', 'controller', 'recorder'}
    for name, series in rss.items():
        # Bound: 8 MB from the first quarter to the end (the bag's index grows in the
        # recorder; Python allocators settle in the others).
        early = series[len(series) // 4]
        assert series[-1] - early < 8.0, (name, early, series[-1])
    msgs = read_bag(out / 'bag')
    t = np.array(sorted({m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                         for _, _, m in msgs['/odom']}))
    assert t.size == 6001
    assert np.all(np.diff(t) == 10_000_000)  # no drift, no missed step
    assert '(0 command time-outs)' in (out / 'logs' / 'sim_robot.log').read_text()
    meta = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['custom_data']['dropped_messages'] == '0'
    diag = {}
    for _, _, arr in msgs['/diagnostics']:
        for st in arr.status:
            if st.name.endswith('barrier SMC'):
                diag = {kv.key: kv.value for kv in st.values}
    assert diag['input_waits'] == '0' and diag['timeouts'] == '0'
    # The last report may precede the last step by one diagnostics period (100 steps).
    assert 5901 <= int(diag['steps']) <= 6001
