"""
A stand-in for the part of the ``ros2`` command line that the README's recipes use.

The real command line (ros2cli) is not among the PyPI wheels, so the recipe tests put this
on PATH as ``ros2`` to run the README's lines as written. It does what ros2cli does for:

- ``ros2 run PKG EXE ARGS``: runs the package's executable (here the venv's entry point);
- ``ros2 topic pub --once [--qos-durability D] [--qos-reliability R] TOPIC TYPE VALUES``:
  waits for a matching subscription, publishes the message once (VALUES as YAML), exits;
- ``ros2 topic echo TOPIC [--filter EXPR] [--once]``: subscribes with the publisher's QoS,
  prints each message (for which EXPR, over ``m``, is true) as YAML followed by ``---``;
- ``ros2 lifecycle set NODE TRANSITION``: calls NODE/change_state with the label.

Anything else exits 2, saying so, so that a recipe using more than this fails loudly.
"""

import importlib
import os
import sys
import time

import yaml


def _type(name):
    """Return the message class for 'pkg/msg/Name'."""
    pkg, kind, cls = name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), cls)


def _fill(msg, values):
    """Set the fields of msg from the dict values (nested messages and sequences too)."""
    types = msg.get_fields_and_field_types()
    for key, val in (values or {}).items():
        if key not in types:
            raise SystemExit(f'ros2 topic pub: {type(msg).__name__} has no field {key!r}')
        kind = types[key]
        if isinstance(val, dict):
            _fill(getattr(msg, key), val)
        elif isinstance(val, list) and kind.startswith('sequence<') and '/' in kind:
            cls = _type(kind[len('sequence<'):].rstrip('>').split(',')[0].replace('/', '/msg/'))
            items = []
            for v in val:
                m = cls()
                _fill(m, v)
                items.append(m)
            setattr(msg, key, items)
        else:
            current = getattr(msg, key)
            setattr(msg, key, float(val) if isinstance(current, float) else val)


def _to_plain(msg):
    if hasattr(msg, 'get_fields_and_field_types'):
        return {k: _to_plain(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)):
        return [_to_plain(m) for m in msg]
    if hasattr(msg, 'tolist'):  # numpy and array.array fields (covariances)
        return msg.tolist()
    if isinstance(msg, bytes):  # byte and char fields
        return list(msg)
    return msg


def _node(name):
    import rclpy
    rclpy.init()
    return rclpy.create_node(name)


def _options(args, flags, switches=()):
    """Split args into ({flag: value}, {switch}, positionals)."""
    opts, on, pos = {}, set(), []
    i = 0
    while i < len(args):
        if args[i] in flags:
            opts[args[i]] = args[i + 1]
            i += 2
        elif args[i] in switches:
            on.add(args[i])
            i += 1
        elif args[i].startswith('-'):
            raise SystemExit(f'ros2 (test stand-in): option {args[i]} not supported')
        else:
            pos.append(args[i])
            i += 1
    return opts, on, pos


def pub(args):
    """ros2 topic pub --once: wait for a subscription, publish once, exit."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    opts, on, pos = _options(args, ('--qos-durability', '--qos-reliability'), ('--once',))
    if '--once' not in on:
        raise SystemExit('ros2 (test stand-in): topic pub only with --once')
    topic, kind, values = pos[0], pos[1], (pos[2] if len(pos) > 2 else '{}')
    msg = _type(kind)()
    _fill(msg, yaml.safe_load(values))
    qos = QoSProfile(depth=1, durability=DurabilityPolicy[
        opts.get('--qos-durability', 'volatile').upper()], reliability=ReliabilityPolicy[
        opts.get('--qos-reliability', 'reliable').upper()])
    node = _node('ros2_topic_pub')
    p = node.create_publisher(type(msg), topic, qos)
    print('Waiting for at least 1 matching subscription(s)...', flush=True)
    while p.get_subscription_count() < 1:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(f'publisher: beginning loop\npublishing #1: {msg}\n', flush=True)
    p.publish(msg)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)


def echo(args):
    """ros2 topic echo: the publisher's QoS, each message as YAML and ---."""
    import rclpy
    from rclpy.qos import QoSProfile
    opts, on, pos = _options(args, ('--filter',), ('--once',))
    topic = pos[0] if pos[0].startswith('/') else '/' + pos[0]
    node = _node('ros2_topic_echo')
    while True:
        info = node.get_publishers_info_by_topic(topic)
        if info:
            break
        rclpy.spin_once(node, timeout_sec=0.1)
    q = info[0].qos_profile
    qos = QoSProfile(depth=10, durability=q.durability, reliability=q.reliability)
    cls = _type(info[0].topic_type)
    done = []

    def show(m):
        if done and '--once' in on:
            return
        if '--filter' in opts and not eval(opts['--filter'], {'m': m}):  # noqa: S307
            return
        print(yaml.safe_dump(_to_plain(m), default_flow_style=False, sort_keys=False)
              + '---', flush=True)
        done.append(m)

    node.create_subscription(cls, topic, show, qos)
    while not (done and '--once' in on):
        rclpy.spin_once(node, timeout_sec=0.1)


def lifecycle_set(args):
    """ros2 lifecycle set NODE TRANSITION: call NODE/change_state with the label."""
    import rclpy
    from lifecycle_msgs.srv import ChangeState
    name, label = args
    node = _node('ros2_lifecycle')
    cli = node.create_client(ChangeState, f'{name}/change_state')
    if not cli.wait_for_service(timeout_sec=10.0):
        raise SystemExit(f'{name}/change_state: no such service')
    req = ChangeState.Request()
    req.transition.label = label
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
    ok = fut.result() is not None and fut.result().success
    print('Transitioning successful' if ok else 'Transitioning failed', flush=True)
    return 0 if ok else 1


def main(argv):
    """Dispatch as ros2 would."""
    if argv[:1] == ['run']:
        exe = os.path.join(os.path.dirname(sys.executable), argv[2])
        os.execv(exe, [exe, *argv[3:]])
    if argv[:2] == ['topic', 'pub']:
        return pub(argv[2:])
    if argv[:2] == ['topic', 'echo']:
        return echo(argv[2:])
    if argv[:2] == ['lifecycle', 'set']:
        return lifecycle_set(argv[2:])
    sys.stderr.write(f'ros2 (test stand-in): {" ".join(argv)} is not supported\n')
    return 2


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]) or 0)
