"""The package's shape: no import cycle, parameter names read only where they belong."""

import ast
from pathlib import Path

from btsmc_ros.core.params import SPECS

PKG = Path(__file__).resolve().parents[1] / 'btsmc_ros'


def _modules():
    out = {}
    for f in PKG.rglob('*.py'):
        parts = f.relative_to(PKG.parent).with_suffix('').parts
        out['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = f
    return out


def _imports(name, path, mods):
    """Modules of the package that ``name`` imports, at any depth of its code."""
    pkg = name if path.name == '__init__.py' else name.rsplit('.', 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                head = pkg.split('.')[:len(pkg.split('.')) - node.level + 1]
                base = '.'.join(head + ([node.module] if node.module else []))
            # `from . import x` names module x; `from .m import f` names m.
            for target in [base] + [f'{base}.{a.name}' for a in node.names]:
                if target in mods and target != name and mods[target].name != '__init__.py':
                    found.add(target)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in mods)
    return found


def test_no_module_imports_itself_back():
    mods = _modules()
    graph = {m: _imports(m, f, mods) for m, f in mods.items()}
    cycles = []

    def visit(start, node, path):
        for n in graph[node]:
            if n == start:
                cycles.append(path)
            elif n not in path:
                visit(start, n, path + [n])
    for m in graph:
        visit(m, m, [m])
    assert not cycles, cycles[:3]


def test_the_core_reads_parameter_names_in_the_schema_and_the_factory_only():
    read = []
    for f in sorted((PKG / 'core').glob('*.py')):
        if f.name in ('params.py', 'factory.py'):
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            key = getattr(node, 'slice', None) if isinstance(node, ast.Subscript) else None
            if isinstance(key, ast.Constant) and key.value in SPECS:
                read.append(f'{f.name}:{node.lineno} {key.value}')
    assert not read, read
