"""
node_set: several of the package's nodes in one process, on one executor.

The same node classes as the separate executables, composed in one process as a ROS 2
component container composes nodes: messages between them still go through the
middleware, but with no process switch on the step chain. `scripts/nodes.sh --one-process`
and `scripts/demo.sh --one-process` use it; separate processes stay the default.

    ros2 run btsmc_ros node_set --nodes observer,reference,controller,sim_robot
      --ros-args --params-file config/recommended.yaml -p use_sim_time:=true

Every node takes the same --ros-args (parameters, remappings, namespace); sim_robot keeps
the system clock whatever use_sim_time says, because it is the one that publishes /clock.
The run ends when a node is done (sim_robot at the end of sim.duration with
sim.exit_at_end) or on SIGINT/SIGTERM.
"""

import sys

from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args

from .common import run_nodes

NODE_NAMES = ('recorder', 'observer', 'reference', 'controller', 'sim_robot')


def _factory(name):
    """Return a callable that builds node ``name`` (imported lazily: only what is asked)."""
    if name == 'recorder':
        from .recorder import Recorder as cls
    elif name == 'observer':
        from .observer import ObserverNode as cls
    elif name == 'reference':
        from .reference import ReferenceNode as cls
    elif name == 'controller':
        from .controller import ControllerNode as cls
    else:
        from .sim_robot import SimRobot as cls
    if name == 'sim_robot':
        return lambda: cls(parameter_overrides=[Parameter('use_sim_time', value=False)])
    return cls


def parse_nodes(argv):
    """Return the node names of ``--nodes a,b,c`` in argv (all of them by default)."""
    args = remove_ros_args(argv)[1:]
    names = list(NODE_NAMES)
    if '--nodes' in args:
        i = args.index('--nodes')
        if i + 1 >= len(args):
            raise SystemExit('node_set: --nodes needs a comma-separated list')
        names = [n for n in args[i + 1].split(',') if n]
    bad = [n for n in names if n not in NODE_NAMES]
    if bad or not names:
        raise SystemExit(f'node_set: --nodes {bad or names}: choose from {NODE_NAMES}')
    # Created in this order: readers first, the robot (which waits for them) last.
    return sorted(names, key=NODE_NAMES.index)


def main(args=None):
    """Run the chosen nodes in this process."""
    argv = sys.argv if args is None else args
    return run_nodes([_factory(n) for n in parse_nodes(argv)], argv)


if __name__ == '__main__':
    raise SystemExit(main())
