"""
Build any reference from plain data: a built-in trajectory (references.py) or a path.

Its own module so that neither references.py nor path_reference.py (which builds on
references.Reference) needs to import the other.
"""

from .path_reference import PathReference
from .references import TYPES


def from_spec(spec):
    """Build a reference from plain data, e.g. ``{'type': 'circle', 'radius': 2.0}``."""
    if isinstance(spec, str):
        spec = {'type': spec}
    spec = dict(spec)
    kind = spec.pop('type', None)
    if kind == 'path':
        return PathReference(**spec)
    if kind not in TYPES:
        raise ValueError(f'reference type must be one of {sorted(TYPES) + ["path"]}, '
                         f'got {kind!r}')
    try:
        return TYPES[kind](**spec)
    except TypeError as exc:
        raise ValueError(f'reference {kind!r}: {exc}') from None
