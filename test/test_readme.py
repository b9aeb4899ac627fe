"""The README's commands as written: executables, params files, parameters, tool options."""

import re
import shlex
import subprocess

from btsmc_ros.core.params import load_preset, read_params_file, SPECS
from dds import ROOT, VENV
import pytest
import yaml

ROS_PARAMS = ('use_sim_time',)


def readme_blocks():
    """Return the text of each of the README's shell code blocks."""
    return re.findall(r'```(?:bash|sh)?\n(.*?)```', (ROOT / 'README.md').read_text(), re.S)


def readme_commands():
    """Return the README's shell command lines (continuations joined, comments cut)."""
    lines = []
    for block in readme_blocks():
        block = block.replace('\\\n', ' ')
        for line in block.split('\n'):
            line = line.strip()
            if line and not line.startswith('#'):
                lines.append(line)
    return lines


def _tokens(line):
    line = re.sub(r'\s+&$', '', line)
    try:
        return shlex.split(line, comments=True)
    except ValueError:  # an unfinished quote: a multi-line message, not a command
        return []


def _check_ros_args(args, made, tmp):
    """Check --params-file, -p and the files of one `ros2 run` line; return the files."""
    files = []
    i = 0
    while i < len(args):
        a = args[i]
        if a == '--params-file':
            name = args[i + 1].replace('src/btsmc_ros/', '')
            i += 2
            if name in made:
                if (tmp / name).is_file():  # written by a printf of the recipe
                    files.append(tmp / name)
                continue  # written by a run on the robot (identify, btsmc-identify)
            assert (ROOT / name).is_file(), f'--params-file {name}: no such file'
            files.append(ROOT / name)
        elif a == '-p':
            name, _, value = args[i + 1].partition(':=')
            if name.startswith('qos_overrides.') or name in ROS_PARAMS:
                pass
            else:
                assert name in SPECS, f'-p {name}: no such parameter'
                SPECS[name].validate(yaml.safe_load(value))
            i += 2
        else:
            i += 1
    return files


def test_every_readme_command_names_what_exists(tmp_path):
    made = set()
    checked = 0
    for line in readme_commands():
        tok = _tokens(line)
        if not tok:
            continue
        if tok[0] == 'printf' and '>' in tok:
            # A params file the recipe writes: write it here and check it below.
            subprocess.run(line, shell=True, cwd=tmp_path, check=True)
            made.add(tok[tok.index('>') + 1])
            continue
        for key in ('identify.output:=', '--out'):
            for j, t in enumerate(tok):
                if t.startswith(key) and key.endswith('='):
                    made.add(t[len(key):])
                elif t == key and j + 1 < len(tok):
                    made.add(tok[j + 1])
        if tok[:3] == ['ros2', 'run', 'btsmc_ros']:
            exe = tok[3]
            assert (VENV / 'lib' / 'btsmc_ros' / exe).is_file(), f'{line}: no executable {exe}'
            args = tok[tok.index('--ros-args') + 1:] if '--ros-args' in tok else []
            params = {}
            for f in _check_ros_args(args, made, tmp_path):
                params.update(read_params_file(f))
            load_preset('recommended', params)  # every value of those files in its range
            checked += 1
        elif tok[0].startswith('btsmc-'):
            exe = VENV / 'bin' / tok[0]
            assert exe.is_file(), f'{line}: no tool {tok[0]}'
            helptext = subprocess.run([exe, *[t for t in tok[1:2] if not t.startswith('-')
                                              and tok[0] == 'btsmc-bag'], '--help'],
                                      capture_output=True, text=True, timeout=60).stdout
            for opt in (t for t in tok[1:] if t.startswith('--')):
                assert opt in helptext, f'{line}: {tok[0]} has no option {opt}'
            checked += 1
        elif tok[0] == 'bash' and tok[1].startswith('scripts/'):
            script = ROOT / tok[1]
            assert script.is_file(), f'{line}: no {tok[1]}'
            for opt in (t for t in tok[2:] if t.startswith('--')):
                assert opt in script.read_text(), f'{line}: {tok[1]} has no option {opt}'
            checked += 1
    assert checked >= 15, checked


@pytest.mark.parametrize('preset', sorted(p.stem for p in (ROOT / 'config').glob('*.yaml')
                                          if p.stem != 'waypoints_example'))
def test_every_shipped_params_file_loads(preset):
    load_preset(preset)
