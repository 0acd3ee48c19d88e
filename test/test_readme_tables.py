"""The README documents every sim_node parameter, topic and service, and every executable."""

from importlib import metadata
import re

from helpers.paths import share_dir
from para2body_ros.ros.parameters import SPECS
from para2body_ros.ros.sim_node import COMMANDS, OUTPUTS


def _readme():
    return (share_dir() / 'README.md').read_text()


def _table_names(text):
    """Return every backquoted name that opens a table row (``| `a`, `b` | ...``)."""
    names = set()
    for line in text.splitlines():
        match = re.match(r'\|\s*((?:`[^`]+`[,\s]*)+)\|', line)
        if match:
            names.update(re.findall(r'`([^`]+)`', match.group(1)))
    return names


def test_every_parameter_has_a_row():
    documented = _table_names(_readme())
    missing = sorted(set(SPECS) - documented)
    assert not missing, f'parameters missing from the README tables: {missing}'


def test_every_topic_and_service_has_a_row():
    documented = _table_names(_readme())
    wanted = set(OUTPUTS) | set(COMMANDS) | {'reset', 'pause', 'step'}
    missing = sorted(wanted - documented)
    assert not missing, f'topics/services missing from the README tables: {missing}'


def test_every_executable_is_mentioned():
    text = _readme()
    scripts = {ep.name for ep in metadata.distribution('para2body_ros').entry_points
               if ep.group == 'console_scripts'}
    missing = sorted(name for name in scripts if f'`{name}' not in text)
    assert not missing, f'executables the README never mentions: {missing}'
