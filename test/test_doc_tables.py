"""
The manual's tables that mirror the code agree with it.

``doc/sim_node.md``: one row per parameter, with the type, unit, default, range and when it may
change that the node itself declares, and a row for every topic and service. ``doc/
release_point.md``: every parameter and topic of ``carp_release``. The option tables of the
commands (``doc/studies.md``, ``doc/release_point.md``, ``doc/recording.md``) list exactly the
options their ``--help`` shows. ``README.md``: a row, with a link, for every executable.
"""

from importlib import metadata
import re

from helpers import docs
from para2body_ros.physics import table1
from para2body_ros.ros import carp_release, parameters
from para2body_ros.ros.sim_node import COMMANDS, OUTPUTS
import pytest

TYPE_NAMES = {bool: 'bool', int: 'integer', float: 'double', str: 'string',
              list: 'double array'}


def _default_text(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f'`{value}`' if value else "`''`"
    if isinstance(value, list):
        return '`[' + ', '.join(f'{v:g}' for v in value) + ']`'
    return f'{value:g}'


def _range_text(spec):
    if spec.is_array:
        return spec.accepted()
    if spec.choices:
        return 'one of ' + ', '.join(repr(choice) for choice in spec.choices)
    if spec.low is None or isinstance(spec.default, bool):
        return ''
    low = '[' if spec.low_closed else '('
    high = ']' if spec.high_closed else ')'
    return f'{low}{spec.low:g}, {spec.high:g}{high}'


def _changes_text(spec):
    if spec.read_only:
        return 'read-only'
    return 'while carried (new run)' if spec.carried_only else 'any time'


def _sim_node_parameter_rows():
    rows = docs.table_rows('doc/sim_node.md', first_header='name')
    return {row[0].strip('`'): row for row in rows}


def test_every_sim_node_parameter_has_its_row():
    rows = _sim_node_parameter_rows()
    assert sorted(set(parameters.SPECS) - set(rows)) == [], 'parameters without a row'
    assert sorted(set(rows) - set(parameters.SPECS)) == [], 'rows of no parameter'


@pytest.mark.parametrize('name', sorted(parameters.SPECS))
def test_a_sim_node_parameter_row_says_what_the_node_declares(name):
    spec = parameters.SPECS[name]
    defaults = parameters.physics_values(table1.case(1))  # the physics defaults: case 1
    default = defaults.get(name, spec.default)
    row = _sim_node_parameter_rows()[name]
    expected = [f'`{name}`', TYPE_NAMES[type(spec.default)], spec.unit or '–',
                _default_text(default), _range_text(spec)]
    assert row[:5] == expected, 'doc/sim_node.md, the parameter table'
    assert row[5].startswith(_changes_text(spec)), row[5]
    assert row[6], 'a parameter row needs a description'


def test_every_sim_node_topic_and_service_has_a_row():
    documented = docs.first_cell_names(docs.table_rows('doc/sim_node.md', first_header='topic'))
    assert sorted(set(OUTPUTS) - documented) == [], 'topics without a row'
    services = docs.first_cell_names(
        docs.table_rows('doc/sim_node.md', first_header='service'))
    assert services == set(COMMANDS) | {'reset', 'pause', 'step'}


def test_every_carp_release_parameter_and_topic_has_a_row():
    rows = docs.table_rows('doc/release_point.md', first_header='parameter')
    assert sorted(set(carp_release.SPECS) - docs.first_cell_names(rows)) == []
    assert sorted(docs.first_cell_names(rows) - set(carp_release.SPECS)) == []
    for row in rows:
        names = re.findall(r'`([^`]+)`', row[0])
        spec = carp_release.SPECS[names[0]]
        assert row[1] in (TYPE_NAMES[type(spec.default)], 'as sim_node'), row
        if len(names) == 1 and row[4] != 'as sim_node':
            assert row[4] == spec.accepted() or (
                spec.low is None and row[4]), (row, spec.accepted())
    topics = docs.table_rows('doc/release_point.md', first_header='topic')
    directions = {re.findall(r'`([^`]+)`', row[0])[0]: row[3] for row in topics}
    assert directions == {**dict.fromkeys(carp_release.INPUTS, 'in'),
                          **dict.fromkeys(carp_release.OUTPUTS, 'out')}


def _help_options(run_exe, name):
    """Return the options a command's ``--help`` lists (its option column, aliases too)."""
    text = run_exe([name, '--help']).check().stdout
    options = set()
    for line in text.splitlines():
        if re.match(r'^ {2}-', line):
            column = re.split(r'\s{2,}', line.strip())[0]
            options.update(re.findall(r'--[a-z][a-z0-9-]*[a-z0-9]', column))
    if '--ros-args' in text:  # ROS arguments: named in the help, parsed by rclpy
        options.add('--ros-args')
    return options - {'--help'}


@pytest.mark.parametrize('name, page, section', [
    ('sweep', 'doc/studies.md', '## sweep'),
    ('montecarlo', 'doc/studies.md', '## montecarlo'),
    ('carp', 'doc/release_point.md', '## The carp command'),
    ('replay', 'doc/recording.md', '## replay'),
    ('analyze', 'doc/recording.md', '## analyze'),
])
def test_an_option_table_lists_the_commands_options(run_exe, name, page, section):
    text = docs.read(page)
    start = text.index(f'\n{section}')
    end = text.find('\n## ', start + 1)
    part = text[start:end if end > 0 else None]
    table = []
    for line in part.splitlines():
        if line.startswith('| option |'):
            table = []
        if line.startswith('|'):
            table.append(line)
        elif table and table[0].startswith('| option |'):
            break
    documented = set()
    for line in table[2:]:
        first = line.split('|')[1]
        documented.update(re.findall(r'--[a-z][a-z0-9-]*[a-z0-9]', first))
    shown = _help_options(run_exe, name)
    assert sorted(shown - documented) == [], f'{page}: options of `{name} --help` without a row'
    assert sorted(documented - shown) == [], f'{page}: rows of options `{name}` does not have'


def test_every_executable_has_a_row_in_the_readme():
    rows = docs.table_rows('README.md', first_header='executable')
    scripts = {ep.name for ep in metadata.distribution('para2body_ros').entry_points
               if ep.group == 'console_scripts'}
    documented = {re.findall(r'`([^`]+)`', row[0])[0]: row[2] for row in rows}
    assert set(documented) == scripts, 'README.md: one row per executable'
    for name, page in documented.items():
        assert re.search(r'\]\((doc/[^)]+)\)', page), f'README.md: {name} has no page link'
