"""The README's real-robot command against sim_robot's differential drive with every effect on."""

import math

from btsmc_ros import zoo
from dds import read_bag, ROOT, VENV, write_params_file
import numpy as np
import pytest

pytestmark = pytest.mark.dds
ROW = {'effect': 'all', 'rate_hz': 50.0, 'reference': 'circle', 'disturbance': 'push'}


def _last_window_error(t, q, p):
    from btsmc_ros.core.factory import make_reference
    ref = make_reference(p)
    d = np.array([ref.sample(tk).pos for tk in t])
    e = np.hypot(q[:, 0] - d[:, 0], q[:, 1] - d[:, 1])
    return float(e[t >= t[-1] - zoo.WINDOW].max())


def test_real_robot_preset_holds_the_zoo_bound_over_dds(procs, tmp_path):
    run = dict(ROW, controller='real_robot', name='dds')
    p = zoo.run_params(run)
    offline = zoo.run_one(run)
    kanayama = zoo.run_one(dict(run, controller='kanayama'))
    # The robot side of the zoo's "all" row, as a params file for sim_robot.
    robot = {k: v for k, v in p.items() if k.split('.')[0] in ('robot', 'push', 'sim')
             or k.startswith('disturbance.')}
    robot.update({'sim.exit_at_end': True, 'clock.mode': 'lockstep', 'cmd_vel_stamped': True,
                  'lockstep.min_odom_subscribers': 2, 'lockstep.min_clock_subscribers': 1})
    cfg = write_params_file(tmp_path / 'robot.yaml', robot)
    bag = tmp_path / 'bag'
    b = VENV / 'bin'
    remap = ['-r', 'odom:=/diff_drive_controller/odom', '-r',
             'cmd_vel:=/diff_drive_controller/cmd_vel']
    rec = procs.start('recorder', b / 'recorder', '--ros-args', '-p', f'bag.path:={bag}',
                      '-p', 'cmd_vel_stamped:=true', '-p', 'use_sim_time:=true', '-p',
                      'bag.topics:=[/diff_drive_controller/odom,/diff_drive_controller/cmd_vel,'
                      'ground_truth,controller_state]')
    ctl = procs.start('controller', b / 'controller', '--ros-args', '--params-file',
                      ROOT / 'config' / 'diff_drive_robot.yaml', '-p', 'use_sim_time:=true',
                      *remap)
    sim = procs.start('sim_robot', b / 'sim_robot', '--ros-args', '--params-file', cfg,
                      '-r', 'odom:=/diff_drive_controller/odom', '-r',
                      'cmd_vel:=/diff_drive_controller/cmd_vel')
    assert sim.wait(240) == 0, procs.log('sim_robot')[-3000:]
    for x in (ctl, rec):
        procs.stop(x)
    msgs = read_bag(bag)
    truth = [m for _, _, m in msgs['/ground_truth']]
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in truth])
    order = np.argsort(stamps)
    stamps = stamps[order]
    q = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in truth])[order]
    assert len(stamps) == int(zoo.DURATION * 50) + 1
    err = _last_window_error(stamps - stamps[0], q, p)
    print(f'DDS {err:.4f} m, offline {offline["max_error_m"]:.4f} m, '
          f'Kanayama {kanayama["max_error_m"]:.4f} m')
    # The node set computes what the offline zoo computes: same noise, same robot, same law.
    assert err == pytest.approx(offline['max_error_m'], abs=1e-3)
    assert err <= 0.02 and err <= 0.25 * kanayama['max_error_m']
    cmds = [m for _, _, m in msgs['/diff_drive_controller/cmd_vel']]
    assert max(abs(m.twist.linear.x) for m in cmds) <= 0.5 + 1e-12
    assert all(math.isfinite(m.twist.angular.z) for m in cmds)
