"""Nodes of one process: one /clock subscription drives every simulated-time clock."""

import time

from dds import rclpy_context


def test_nodes_of_one_process_share_one_clock_subscription():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from btsmc_ros.nodes.common import share_clock

    with rclpy_context() as ctx:
        sim = [Node(f'sim{i}', context=ctx,
                    parameter_overrides=[Parameter('use_sim_time', value=True)])
               for i in range(3)]
        wall = Node('wall', context=ctx)
        nodes = sim + [wall]

        def clock_readers():
            return sum(s.topic_name == '/clock' for n in nodes for s in n.subscriptions)
        assert clock_readers() == 3
        assert share_clock(nodes) == 2
        assert clock_readers() == 1
        jumps = []
        handle = sim[2].get_clock().create_jump_callback(  # kept: rclpy holds it weakly
            rclpy.clock.JumpThreshold(min_forward=None,
                                      min_backward=rclpy.duration.Duration(nanoseconds=-1)),
            post_callback=lambda j: jumps.append(j))
        pub = wall.create_publisher(Clock, '/clock', 10)
        ex = SingleThreadedExecutor(context=ctx)
        for n in nodes:
            ex.add_node(n)
        for t in (42, 7):  # forward, then back: the jump reaches the third node's callback
            end = time.monotonic() + 5.0
            while time.monotonic() < end and any(
                    n.get_clock().now().nanoseconds != t * 10**9 for n in sim):
                pub.publish(Clock(clock=rclpy.time.Time(seconds=t).to_msg()))
                ex.spin_once(timeout_sec=0.05)
            assert [n.get_clock().now().nanoseconds for n in sim] == [t * 10**9] * 3
        assert jumps, 'the clock of a node without its own /clock reader did not jump back'
        handle.unregister()
        assert wall.get_clock().now().nanoseconds > 10**18  # system time, untouched
        for n in nodes:
            n.destroy_node()
