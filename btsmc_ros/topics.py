"""
The package's topic contract in one place: each topic's last name and its message type.

Used by the parameter defaults (what is recorded and shown), the recorder (what to
subscribe before the graph shows a type), the viewer (the channels it opens at start-up),
btsmc-report (what a bag must hold) and the controller's
/diagnostics name that reports look for. No ROS import: offline tools use it too.
"""

TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
ODOMETRY = 'nav_msgs/msg/Odometry'

TYPES = {
    'odom': ODOMETRY,
    'cmd_vel': TWIST,                 # TwistStamped with cmd_vel_stamped (cmd_vel_type)
    'reference': ODOMETRY,
    'reference_path': 'nav_msgs/msg/Path',
    'disturbance_estimate': TWIST_STAMPED,
    'disturbance': TWIST_STAMPED,     # sim_robot's ground truth of f
    'state_estimate': ODOMETRY,
    'ground_truth': ODOMETRY,         # sim_robot's true pose
    'controller_state': 'std_msgs/msg/Float64MultiArray',
    'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    'clock': 'rosgraph_msgs/msg/Clock',
    'plan': 'nav_msgs/msg/Path',
    'goal_reached': 'std_msgs/msg/Bool',
}
# What the recorder records and the viewer shows unless bag.topics / viewer.topics say
# otherwise (relative names follow the namespace).
RECORDED = ('odom', 'cmd_vel', 'reference', 'reference_path', 'disturbance_estimate',
            'disturbance', 'state_estimate', 'controller_state', '/diagnostics')
VIEWED = ('odom', 'reference', 'reference_path', 'cmd_vel', 'controller_state', 'disturbance',
          'disturbance_estimate', 'state_estimate', 'ground_truth', '/diagnostics')
# Published once and kept for late readers (transient local).
LATCHED = frozenset({'reference_path', 'plan', 'goal_reached'})
# The controller's /diagnostics status is named '<node>: CONTROLLER_DIAGNOSTIC'.
CONTROLLER_DIAGNOSTIC = 'barrier SMC'


def type_of(name, cmd_vel_stamped=False):
    """Return the type the package uses on topic ``name`` (any namespace), or None."""
    base = name.rsplit('/', 1)[-1]
    if base == 'cmd_vel':
        return TWIST_STAMPED if cmd_vel_stamped else TWIST
    return TYPES.get(base)


def readable_types(base):
    """Return the types a reader of ``base`` accepts (cmd_vel: either Twist form)."""
    return (TWIST, TWIST_STAMPED) if base == 'cmd_vel' else (TYPES[base],)
