"""Message classes from type names, for the nodes that take any topic (record, replay, view)."""

import importlib


def message_class(msgtype, missing_ok=False):
    """
    Import the Python class of a type name like 'nav_msgs/msg/Odometry'.

    A service event type 'pkg/srv/Name_Event' is the Event class of the service. With
    missing_ok, a type whose package is not installed gives None instead of ImportError.
    """
    try:
        pkg, kind, name = msgtype.split('/')
        module = importlib.import_module(f'{pkg}.{kind}')
        if hasattr(module, name):
            return getattr(module, name)
        if kind == 'srv' and name.endswith('_Event'):
            return getattr(module, name[:-len('_Event')]).Event
        raise ImportError(f'{msgtype}: no such type in {pkg}.{kind}')
    except (ImportError, ValueError, AttributeError):
        if missing_ok:
            return None
        raise
