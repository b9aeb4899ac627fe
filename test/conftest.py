"""Shared fixtures; the linters run from the package root as on a ROS 2 build farm."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _at_package_root(request):
    """Run linter tests from the package root, where ament_flake8/pep257 look."""
    if request.node.get_closest_marker('linter'):
        old = os.getcwd()
        os.chdir(ROOT)
        yield
        os.chdir(old)
    else:
        yield


@pytest.fixture
def procs(tmp_path):
    """Child processes of one DDS test, each ended by its pid (test/dds.py)."""
    from dds import Procs, ros_env
    p = Procs(ros_env(), tmp_path / 'logs')
    yield p
    p.stop_all()


# What starts ROS 2 processes over DDS: these fixtures, or these words in a test's body.
DDS_FIXTURES = {'procs', 'lockstep_bag', 'live_controller'}
DDS_WORDS = ('ros_env(', 'Procs(', 'nodes.sh', 'demo.sh', 'rclpy.init(')


def pytest_collection_modifyitems(config, items):
    """Mark every test that starts DDS `dds`, so that `-m "not dds"` runs none of them."""
    import inspect
    for item in items:
        fn = getattr(item, 'function', None)
        try:
            body = inspect.getsource(fn) if fn is not None else ''
        except (OSError, TypeError):
            body = ''
        if DDS_FIXTURES & set(getattr(item, 'fixturenames', ())) or any(
                w in body for w in DDS_WORDS):
            item.add_marker(pytest.mark.dds)
