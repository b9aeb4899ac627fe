"""The controller as a managed (lifecycle) node, driven through the standard services."""

import time

from dds import ROOT, RosClient, VENV
import pytest

pytestmark = pytest.mark.dds
CFG = ROOT / 'config' / 'diff_drive_robot.yaml'


def test_managed_controller_follows_the_lifecycle(procs):
    from geometry_msgs.msg import TwistStamped
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from std_srvs.srv import Trigger
    b = VENV / 'bin'
    # A realtime robot on its own clock, publishing odometry whoever listens.
    procs.start('sim_robot', b / 'sim_robot', '--ros-args', '--params-file', CFG, '-p',
                'clock.mode:=realtime', '-p', 'sim.duration:=600.0')
    ctl = procs.start('controller', b / 'controller', '--ros-args', '--params-file', CFG,
                      '-p', 'managed:=true')
    client = RosClient(procs.env, 'lifecycle_manager')
    try:
        node = client.node
        got = []
        node.create_subscription(TwistStamped, 'cmd_vel',
                                 lambda m: got.append((time.monotonic(), m)), 100)
        change = node.create_client(ChangeState, '/controller/change_state')
        get = node.create_client(GetState, '/controller/get_state')
        # Both matched before the first call: a request sent earlier may be lost.
        assert change.wait_for_service(timeout_sec=30.0)
        assert get.wait_for_service(timeout_sec=30.0)
        call, spin = client.call, client.spin

        def state():
            return call(get, GetState.Request(), timeout=5.0, tries=3).current_state.id

        def transition(tid):
            assert call(change, ChangeState.Request(transition=Transition(id=tid))).success

        def has_reset_service():
            names = [n for n, _ in node.get_service_names_and_types()]
            return '/controller/reset' in names

        # Unconfigured: parameters and the lifecycle services only; silent.
        assert state() == State.PRIMARY_STATE_UNCONFIGURED
        spin(2.0)
        assert not got and not has_reset_service()
        transition(Transition.TRANSITION_CONFIGURE)
        assert state() == State.PRIMARY_STATE_INACTIVE
        spin(2.0)
        assert not got, 'an inactive controller published a command'
        assert has_reset_service()
        transition(Transition.TRANSITION_ACTIVATE)
        assert state() == State.PRIMARY_STATE_ACTIVE
        spin(2.0)
        assert len(got) > 40, len(got)  # 50 Hz odometry answered
        assert any(abs(m.twist.linear.x) > 0.01 for _, m in got)
        # Deactivate: one zero command, then nothing.
        n = len(got)
        transition(Transition.TRANSITION_DEACTIVATE)
        done = time.monotonic()
        spin(1.5)
        # The zero may arrive well before the call's answer does (once in the suite, more than
        # 50 ms before): the last command since the request is the one that must be zero.
        after = [m for _, m in got[n:]]
        assert after and after[-1].twist.linear.x == 0.0 and after[-1].twist.angular.z == 0.0
        # After the transition's answer: the commands in flight and the zero (the ones
        # that came while the call waited for its answer were sent while active).
        late = [t for t, _ in got[n:] if t >= done]
        assert len(late) <= 3, len(late)
        k = len(got)
        spin(1.0)
        assert len(got) == k
        # Cleanup destroys what configure made; configure and activate track again.
        transition(Transition.TRANSITION_CLEANUP)
        assert state() == State.PRIMARY_STATE_UNCONFIGURED
        spin(1.0)
        assert not has_reset_service()
        transition(Transition.TRANSITION_CONFIGURE)
        transition(Transition.TRANSITION_ACTIVATE)
        spin(2.0)
        assert len(got) - k > 40
        reset = node.create_client(Trigger, '/controller/reset')
        assert reset.wait_for_service(timeout_sec=10.0)
        assert call(reset, Trigger.Request()).success
        # Shutdown: zero, and the process ends by itself.
        transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
        ctl.wait(10.0)
        assert ctl.returncode == 0, procs.log('controller')[-3000:]
        spin(0.5)
        assert got[-1][1].twist.linear.x == 0.0
    finally:
        client.close()
    log = procs.log('controller')
    assert 'managed: unconfigured' in log and 'deactivate: done' in log


def test_a_callback_taken_before_cleanup_finds_the_node_unconfigured():
    """
    What the executor took before cleanup destroyed its entity runs after it, harmlessly.

    Seen in a suite run: an odometry sample taken in the same executor pass as the
    cleanup request reached the destroyed loop and ended the process.
    """
    from rclpy.parameter import Parameter
    from btsmc_ros.nodes.controller import ControllerNode
    from btsmc_ros.nodes.wire import Odom, Velocity
    from dds import rclpy_context
    from std_srvs.srv import SetBool, Trigger
    with rclpy_context() as ctx:
        node = ControllerNode(context=ctx, parameter_overrides=[
            Parameter('managed', value=True), Parameter('reference.type', value='path')])
        for step in (node.trigger_configure, node.trigger_activate, node.trigger_deactivate,
                     node.trigger_cleanup):
            step()
        assert node.loop is None
        inputs = node.inputs  # the callbacks' owner, as a taken callback still holds it
        odom = Odom(10**9, 'odom', 'base_link', 0.1, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0,
                    0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        inputs._on_odom(odom)
        inputs._on_estimate(Velocity(10**9, 'odom', 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        node.on_time_jump(-10**9)
        inputs._check_waiting()
        inputs.resolve_sources()
        from nav_msgs.msg import Path
        from geometry_msgs.msg import PoseStamped
        plan = Path(poses=[PoseStamped(), PoseStamped()])
        plan.poses[1].pose.position.x = 1.0
        node.plan.odometry(odom)
        node.plan._on_plan(plan)
        node._check_timeout()
        assert not node._on_reset(Trigger.Request(), Trigger.Response()).success
        assert not node._on_enable(SetBool.Request(data=True), SetBool.Response()).success
        assert node.diagnostic_status()[1].startswith('unconfigured')
        # ... and configure, activate track from there.
        node.trigger_configure()
        node.trigger_activate()
        assert node.loop is not None and node.active
        node.destroy_node()
