r"""
btsmc-identify: the robot's command path from a bag, and a params file for the controller.

Reads any rosbag2 bag (MCAP or sqlite3, bags/reader.py) with a nav_msgs/Odometry topic and
a geometry_msgs Twist or TwistStamped command topic, and fits per channel (v, omega) the
delay, lag and gain (core/identification.py). Writes, with --out, a params file to layer
after the real-robot preset:

    btsmc-identify BAG --out my_robot.yaml
    ros2 run btsmc_ros controller --ros-args --params-file config/diff_drive_robot.yaml \\
        --params-file my_robot.yaml

Times: the odometry by its header stamps; a command by the time the bag received it,
moved onto the odometry's stamps by the median of (received - stamp) of the odometry, so
that the delay is counted as the controller counts it, from the stamp of the odometry a
command answers (TwistStamped stamps are not trusted: a teleop stamps with its own clock).
"""

import argparse
import json
from pathlib import Path
import sys

import numpy as np

from . import topics
from .bags.reader import BagError, open_bag
from .core import factory, identification
from .core.model import yaw_from_quaternion
from .core.params import load_preset, ParameterError

ODOM_TYPE = topics.ODOMETRY
CMD_TYPES = topics.readable_types('cmd_vel')


class IdentifyError(ValueError):
    """The bag cannot be used: the message says why and what it has."""


def _pick(bag, types, asked, ending, what):
    if asked:
        if asked not in bag.topics:
            raise IdentifyError(f'{bag.path}: no topic {asked}; it has {sorted(bag.topics)}')
        if bag.topics[asked].msgtype not in types:
            raise IdentifyError(f'{asked} is a {bag.topics[asked].msgtype}, not '
                                f'{" or ".join(types)}')
        return asked
    found = [n for n, t in bag.topics.items() if t.msgtype in types]
    if len(found) > 1:
        named = [n for n in found if n.endswith(ending)]
        found = named if len(named) == 1 else found
    if len(found) != 1:
        raise IdentifyError(f'{bag.path}: {"no" if not found else "more than one"} {what} '
                            f'topic ({" or ".join(types)}) among {sorted(bag.topics)}: name '
                            f'one with --{what}')
    return found[0]


def recording_from_bag(path, odom_topic=None, cmd_topic=None):
    """Return (Recording, odom topic, cmd topic) read from the bag at path."""
    from .bags.writer import typestore
    bag = open_bag(path)
    odom = _pick(bag, (ODOM_TYPE,), odom_topic, 'odom', 'odom')
    cmd = _pick(bag, CMD_TYPES, cmd_topic, 'cmd_vel', 'cmd-vel')
    store = typestore()
    types = {odom: ODOM_TYPE, cmd: bag.topics[cmd].msgtype}
    t_o, l_o, q, l_c, u = [], [], [], [], []
    for log_ns, name, raw in bag.messages([odom, cmd]):
        m = store.deserialize_cdr(raw, types[name])
        if name == odom:
            st = m.header.stamp
            o = m.pose.pose.orientation
            t_o.append(st.sec * 1_000_000_000 + st.nanosec)
            l_o.append(log_ns)
            q.append((m.pose.pose.position.x, m.pose.pose.position.y,
                      yaw_from_quaternion(o.x, o.y, o.z, o.w)))
        else:
            tw = getattr(m, 'twist', m)
            l_c.append(log_ns)
            u.append((tw.linear.x, tw.angular.z))
    if len(t_o) < 20 or len(u) < 2:
        raise IdentifyError(f'{path}: {len(t_o)} messages on {odom} and {len(u)} on {cmd}: '
                            'too few to identify (record 20 s or more while the robot moves)')
    t_o, l_o = np.array(t_o, dtype=np.int64), np.array(l_o, dtype=np.int64)
    offset = int(np.median(l_o - t_o))
    rec = identification.Recording(t_odom=t_o, q=np.array(q),
                                   t_cmd=np.array(l_c, dtype=np.int64) - offset,
                                   u=np.array(u))
    return rec, odom, cmd


def main(argv=None):
    """Command line entry point."""
    ap = argparse.ArgumentParser(
        prog='btsmc-identify', description='Fit the command delay, lag and gain per channel '
        'from a bag with odometry and cmd_vel; write the controller parameters for that robot.')
    ap.add_argument('bag', help='rosbag2 folder, .mcap or .db3 file')
    ap.add_argument('--out', help='write the params file here (else print it)')
    ap.add_argument('--odom', help='odometry topic (default: the one Odometry topic)')
    ap.add_argument('--cmd-vel', help='command topic (default: the one Twist/TwistStamped)')
    ap.add_argument('--preset', default='diff_drive_robot',
                    help='preset the file is layered on, for the observer gains and limits '
                    '(default: diff_drive_robot)')
    ap.add_argument('--json', help='write the figures as JSON here too')
    args = ap.parse_args(argv)
    try:
        rec, odom, cmd = recording_from_bag(args.bag, args.odom, args.cmd_vel)
        ident = identification.identify(rec)
        base = load_preset(args.preset)
    except (BagError, IdentifyError, ParameterError, ValueError, OSError) as exc:
        sys.stderr.write(f'btsmc-identify: {exc}\n')
        return 1
    print(f'{args.bag}: {odom} and {cmd}')
    for line in identification.summary(ident):
        print(line)
    if args.json:
        Path(args.json).write_text(json.dumps(ident.as_dict(), indent=1) + '\n')
    why = identification.untrusted(ident)
    if why:
        sys.stderr.write(f'btsmc-identify: no params file: {why}\n')
        return 1
    text, _ = factory.params_file(ident, base, f'{args.bag} ({odom}, {cmd})')
    if args.out:
        Path(args.out).write_text(text)
        print(f'wrote {args.out}: use it after the preset (--params-file '
              f'config/{args.preset}.yaml --params-file {args.out})')
    else:
        print(text, end='')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
