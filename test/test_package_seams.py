"""
The package's seams: one base error, no import circles, one command-line helper module, sizes.

Read from the installed package's own files (every module imported, every ``import`` statement
parsed), so a new module or class is checked without being listed here.
"""

import ast
import importlib
import inspect
from pathlib import Path

import para2body_ros
from para2body_ros.errors import Para2BodyError

PACKAGE_DIR = Path(para2body_ros.__file__).parent


def _module_names():
    """Return the dotted names of every module of the installed package."""
    names = []
    for path in sorted(PACKAGE_DIR.rglob('*.py')):
        parts = ('para2body_ros',) + path.relative_to(PACKAGE_DIR).with_suffix('').parts
        names.append('.'.join(parts[:-1] if parts[-1] == '__init__' else parts))
    return names


def _imported(module, path):
    """Return the package modules that ``module`` (its source at ``path``) imports anywhere."""
    known = set(_module_names())
    package = module if path.name == '__init__.py' else module.rsplit('.', 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in known)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                base = package.rsplit('.', node.level - 1)[0] if node.level > 1 else package
                base = f'{base}.{node.module}' if node.module else base
            for alias in node.names:
                name = f'{base}.{alias.name}'
                found.add(name if name in known else base)
    return {m for m in found if m in known and m != module
            and not module.startswith(m + '.') and not m.startswith(module + '.')}


# Not errors: a signal that stops a command is a KeyboardInterrupt, which no `except Exception`
# of the code it passes through may take for a failure.
_SIGNALS = {'para2body_ros.cli.Interrupted'}


def test_every_exception_of_the_package_derives_from_its_base_error():
    """Every exception class defined in the package is a :class:`Para2BodyError`."""
    strays, seen = [], 0
    for name in _module_names():
        if name.endswith('.__main__'):
            continue  # importing it runs the command
        module = importlib.import_module(name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == name and issubclass(cls, BaseException):
                seen += 1
                full = f'{name}.{cls.__qualname__}'
                if full in _SIGNALS:
                    assert issubclass(cls, KeyboardInterrupt) and not issubclass(cls, Exception)
                elif not issubclass(cls, Para2BodyError):
                    strays.append(full)
    assert seen >= 20, f'only {seen} exception classes found: is the package installed?'
    assert not strays, f'exceptions outside Para2BodyError: {strays}'


def test_the_base_error_is_found_where_it_always_was():
    from para2body_ros import physics
    assert physics.Para2BodyError is physics.errors.Para2BodyError is Para2BodyError


def test_the_package_has_no_import_circles():
    """No module reaches itself through the imports of the package (lazy ones included)."""
    graph = {}
    for name in _module_names():
        relative = Path(*name.split('.')[1:])
        path = PACKAGE_DIR / relative / '__init__.py'
        if not path.is_file():
            path = (PACKAGE_DIR / relative).with_suffix('.py')
        graph[name] = _imported(name, path)
    circles = []
    for start in graph:
        stack, seen = [(start, (start,))], set()
        while stack:
            node, trail = stack.pop()
            for nxt in graph[node]:
                if nxt == start:
                    circles.append(' -> '.join(trail + (start,)))
                elif nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, trail + (nxt,)))
    assert not circles, circles


def test_one_command_line_helper_module():
    """``para2body_ros.cli`` is the one; the test-only ``paths`` module is not shipped."""
    names = set(_module_names())
    assert 'para2body_ros.cli' in names
    assert not {'para2body_ros.ros.command_line', 'para2body_ros.paths'} & names


def test_one_module_splits_work_over_processes():
    """Only studies/cluster.py forks workers or keeps a module-level hand-over (``global``)."""
    found = set()
    for path in sorted(PACKAGE_DIR.rglob('*.py')):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or '']
            if any(n.split('.')[0] in ('multiprocessing', 'concurrent') for n in names) \
                    or isinstance(node, ast.Global):
                found.add(path.relative_to(PACKAGE_DIR).as_posix())
    assert found == {'studies/cluster.py'}, sorted(found)


def test_sim_node_is_the_wiring_and_no_room_of_ros_is_large():
    """``sim_node.py`` stays the wiring (≤ 300 lines); no module of ``ros/`` over 500."""
    ros = PACKAGE_DIR / 'ros'
    lines = {path.name: len(path.read_text().splitlines()) for path in ros.glob('*.py')}
    assert lines['sim_node.py'] <= 300, lines['sim_node.py']
    assert {name: n for name, n in lines.items() if n > 500} == {}
