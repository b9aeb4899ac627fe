"""Build script of btsmc_ros (ament_python: colcon on a ROS 2 install, or pip)."""

import glob
import os
import sys

from setuptools import find_packages, setup

PACKAGE = 'btsmc_ros'
NODES = ['sim_robot', 'reference', 'observer', 'controller', 'recorder', 'replay', 'node_set',
         'viewer', 'identify']
TOOLS = {'btsmc-bench': 'btsmc_ros.bench:main', 'btsmc-report': 'btsmc_ros.report:main',
         'btsmc-bag': 'btsmc_ros.bags.tool:main', 'btsmc-identify': 'btsmc_ros.identify:main'}

entry_points = [f'{n} = {PACKAGE}.nodes.{n}:main' for n in NODES
                if os.path.exists(os.path.join(PACKAGE, 'nodes', f'{n}.py'))]
entry_points += [f'{k} = {v}' for k, v in TOOLS.items()]

data_files = [
    ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
    (f'share/{PACKAGE}', ['package.xml']),
    (f'share/{PACKAGE}/config', sorted(glob.glob('config/*.yaml') + glob.glob('config/*.json'))),
]


def lib_wrappers():
    """
    Shell wrappers in lib/btsmc_ros/ for a wheel install, where `ros2 run` looks.

    colcon honours setup.cfg's install_scripts=$base/lib/btsmc_ros, but a wheel installed
    by pip ignores it and puts the console scripts in <prefix>/bin only. Each wrapper
    execs the console script of the same name in <prefix>/bin.
    """
    out_dir = os.path.join('build', 'lib_wrappers')
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for line in entry_points:
        name = line.split('=')[0].strip()
        path = os.path.join(out_dir, name)
        with open(path, 'w') as fh:
            fh.write('#!/bin/sh\n'
                     '# ros2 run looks in <prefix>/lib/btsmc_ros; pip installs in <prefix>/bin.\n'
                     f'exec "$(dirname "$0")/../../bin/{name}" "$@"\n')
        os.chmod(path, 0o755)
        paths.append(path)
    return paths


# Only wheels (pip install, editable or not) need the wrappers; colcon's setup.py
# install/develop puts the real scripts in lib/btsmc_ros through setup.cfg.
if any(cmd in sys.argv for cmd in ('bdist_wheel', 'editable_wheel')):
    data_files.append((f'lib/{PACKAGE}', lib_wrappers()))

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=data_files,
    install_requires=['setuptools', 'numpy', 'PyYAML'],
    zip_safe=True,
    maintainer='btsmc_ros maintainers',
    maintainer_email='maintainers@btsmc-ros.invalid',
    description='Learning observer and barrier sliding mode control for unicycle robots.',
    license='Apache-2.0',
    entry_points={'console_scripts': entry_points},
)
