"""
The manual holds together.

A short README that starts with the two set-up commands, a page in ``doc/`` for each job linked
from it, and every relative link and anchor resolving.

The pages are read where they are installed (``share/para2body_ros/``), so what a colcon or pip
user gets is what is checked.
"""

import re

from helpers import docs
from helpers.env import PACKAGE_SHARE, REPO
import pytest

LINK = re.compile(r'!?\[(?:[^\]`]|`[^`]*`)*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')

PAGES = ['install', 'sim_node', 'release_point', 'studies', 'foxglove', 'recording',
         'performance', 'development', 'physics', 'reproduce', 'core']


def test_every_page_of_the_source_is_installed():
    source = {f'doc/{p.name}' for p in (REPO / 'doc').glob('*.md')}
    assert set(docs.pages()) - {'README.md'} == source or not (REPO / 'doc').is_dir()
    assert sorted(f'doc/{name}.md' for name in PAGES) == sorted(set(docs.pages()) - {'README.md'})


def test_the_readme_is_short_and_starts_with_the_two_set_up_commands():
    text = docs.read('README.md')
    assert len(text.splitlines()) <= 200
    first = docs.blocks('README.md')[0]
    commands = [line.split('#')[0].strip() for line in first.text.splitlines()]
    assert commands == ['make run', 'make test'], 'README.md must open with make run, make test'
    assert text.index('```') < text.index('\n## '), 'the set-up commands come first'


def test_the_readme_links_every_page():
    linked = {m.group(1).split('#')[0] for _, line in docs.prose_lines('README.md')
              for m in LINK.finditer(line)}
    assert sorted(set(docs.pages()) - {'README.md'} - linked) == []


def _links():
    for name in docs.pages():
        for number, line in docs.prose_lines(name):
            line = re.sub(r'``[^`]*``|`[^`]*`', '', line)  # no links inside inline code
            for match in LINK.finditer(line):
                yield name, number, match.group(1)


@pytest.mark.parametrize('page', sorted(docs.pages()))
def test_every_relative_link_and_anchor_resolves(page):
    broken = []
    for name, number, target in _links():
        if name != page or re.match(r'^[a-z][a-z0-9+.-]*:', target):  # http:, mailto:, ...
            continue
        path, _, anchor = target.partition('#')
        here = docs.pages()[name].parent
        resolved = (here / path).resolve() if path else docs.pages()[name]
        if not resolved.exists():
            broken.append(f'{name}:{number}: {target} (no such file)')
            continue
        if anchor:
            rel = resolved.relative_to(PACKAGE_SHARE.resolve()).as_posix()
            if rel not in docs.pages():
                broken.append(f'{name}:{number}: {target} (an anchor into a non-page)')
            elif anchor not in docs.anchors(rel):
                broken.append(f'{name}:{number}: {target} (no heading #{anchor} in {rel})')
    assert broken == []


def test_the_slugs_are_githubs():
    assert docs.slug('Frame (REP-103)') == 'frame-rep-103'
    assert docs.slug('The carp_release node') == 'the-carp_release-node'
    assert docs.slug('montecarlo: Monte Carlo dispersion') == 'montecarlo-monte-carlo-dispersion'
    assert docs.slug('Open a recorded run, and the layout') == 'open-a-recorded-run-and-the-layout'
    assert docs.slug('`replay --foxglove-port`') == 'replay---foxglove-port'


def _pins(path):
    pins = {}
    for line in path.read_text().splitlines():
        match = re.match(r'^([A-Za-z0-9_.-]+)==(\S+)', line)
        if match:
            pins[match.group(1).lower()] = match.group(2)
    return pins


def test_the_versions_the_install_page_names_are_the_locks():
    locked = {**_pins(REPO / 'requirements.txt'), **_pins(REPO / 'requirements-dev.txt')}
    named = re.findall(r'([A-Za-z0-9_.-]+)==([0-9][^\s`"]*)', docs.read('doc/install.md'))
    assert named, 'doc/install.md names pinned versions'
    for name, version in named:
        assert locked.get(name.lower()) == version, f'doc/install.md: {name}=={version}'
