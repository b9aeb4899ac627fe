"""Every parameter changed at run time: refused with a reason, or applied; never a crash."""

from btsmc_ros.core.factory import DYNAMIC
from btsmc_ros.core.params import SPECS
from btsmc_ros.nodes.wire import Odom
from dds import rclpy_context
import pytest


def another_value(name, value):
    """Return a valid value of the parameter's kind other than ``value`` where there is one."""
    spec = SPECS[name]

    def number(x, integer=False):
        lo = -1e9 if spec.lo is None else spec.lo
        hi = 1e9 if spec.hi is None else spec.hi
        step = 1 if integer else (abs(x) * 0.1 or 0.1)
        y = x + step if x + step <= hi else x - step
        y = min(max(y, lo), hi)
        return int(y) if integer else float(y)
    if spec.kind == 'bool':
        return not value
    if spec.choices:
        return next((c for c in spec.choices if c != value), value)
    if spec.kind == 'int':
        return number(value, integer=True)
    if spec.kind == 'float':
        return number(value)
    if spec.length is not None:
        return [number(x) for x in value]
    return value  # str and str[]: the same value, set again


def odom_at(k):
    return Odom(k * 20_000_000, 'odom', 'base_link', 0.01 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
                0.5, 0.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize('enabled', [True, False], ids=['commanding', 'disabled'])
def test_every_controller_parameter_set_at_run_time(enabled):
    from rclpy.parameter import Parameter
    from btsmc_ros.nodes.controller import ControllerNode
    with rclpy_context() as ctx:
        node = ControllerNode(context=ctx)
        node.enabled = enabled
        node.loop.set_enabled(enabled)
        k = 0
        refused, rebuilt = [], []
        for name in sorted(node.p):
            before, loop = node.p[name], node.loop
            new = another_value(name, before)
            res = node.set_parameters([Parameter(name, value=new)])[0]
            if res.successful:
                assert node.p[name] == SPECS[name].validate(new), name
                if node.loop is not loop:
                    rebuilt.append(name)
            else:
                assert res.reason, name
                assert node.p[name] == before, name
                refused.append(name)
            for _ in range(3):  # the loop still takes odometry after the change
                k += 1
                node.inputs._on_odom(odom_at(k))
        # Under way, what would restart the loop is refused; what applies in place keeps it.
        assert not set(rebuilt) & set(DYNAMIC)
        if enabled:
            assert not rebuilt, rebuilt
        else:
            assert 'gain.eps' in rebuilt
        # Read at start-up only, so refused in either case; what applies in place, taken.
        assert {'cmd_vel_stamped', 'managed', 'input_wait'} <= set(refused), refused
        assert not set(refused) & set(DYNAMIC), refused
        if enabled:
            assert {'gain.eps', 'reference.type', 'control.k_p'} <= set(refused)
        node.destroy_node()


@pytest.mark.parametrize('node_class', ['observer.ObserverNode', 'reference.ReferenceNode',
                                        'sim_robot.SimRobot'])
def test_every_parameter_of_the_other_nodes_set_at_run_time(node_class):
    import importlib
    from rclpy.parameter import Parameter
    module, cls = node_class.split('.')
    make = getattr(importlib.import_module(f'btsmc_ros.nodes.{module}'), cls)
    with rclpy_context() as ctx:
        node = make(context=ctx)
        for name in sorted(node.p):
            before = node.p[name]
            res = node.set_parameters([Parameter(name, value=another_value(name, before))])[0]
            assert res.successful or (res.reason and node.p[name] == before), name
        node.destroy_node()
