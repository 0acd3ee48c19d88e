"""
The manual as installed: ``README.md`` and ``doc/*.md`` under ``share/para2body_ros/``.

Parsing shared by the docs tests: pages, their fenced code blocks (with the runnable marker of
``doc/development.md``), their tables, headings and GitHub-style anchors.
"""

from dataclasses import dataclass
import re

from helpers.env import PACKAGE_SHARE

DOC_DIR = PACKAGE_SHARE / 'doc'

FENCE = re.compile(r'^(`{3,})(.*)$')


def pages():
    """Return ``{name: path}`` of the installed README and every page of ``doc/``."""
    found = {'README.md': PACKAGE_SHARE / 'README.md'}
    found.update({f'doc/{p.name}': p for p in sorted(DOC_DIR.glob('*.md'))})
    return found


def read(name):
    """Return the text of page ``name`` (``'README.md'`` or ``'doc/<page>.md'``)."""
    return pages()[name].read_text(encoding='utf-8')


@dataclass(frozen=True)
class Block:
    """A fenced code block: its page, the line of its opening fence, info words and text."""

    page: str
    line: int
    info: tuple
    text: str

    @property
    def language(self):
        """Return the first word of the info string: the language, or ``''`` without one."""
        return self.info[0] if self.info else ''

    @property
    def runnable(self):
        """Return whether the info string marks the block to be run: ``<language> runnable``."""
        return 'runnable' in self.info[1:]


def blocks(name):
    """Return the fenced code blocks of page ``name``, in order."""
    found = []
    fence = None
    for number, line in enumerate(read(name).splitlines(), 1):
        match = FENCE.match(line)
        if fence is None:
            if match:
                fence, start, body = match.group(1), number, []
                info = tuple(match.group(2).split())
        elif line.strip() == fence:
            found.append(Block(name, start, info, '\n'.join(body) + '\n'))
            fence = None
        else:
            body.append(line)
    assert fence is None, f'{name}: the code block of line {start} is never closed'
    return found


def prose_lines(name):
    """Return ``(line number, line)`` of page ``name`` outside fenced code blocks."""
    fence = None
    for number, line in enumerate(read(name).splitlines(), 1):
        match = FENCE.match(line)
        if fence is None and match:
            fence = match.group(1)
        elif fence is not None and line.strip() == fence:
            fence = None
        elif fence is None:
            yield number, line


def table_rows(name, first_header=None):
    """
    Return the body rows of the tables of page ``name``, each a list of its stripped cells.

    :param first_header: only tables whose first header cell is this text.
    """
    rows, header, in_table = [], None, False
    for _, line in prose_lines(name):
        if not line.startswith('|'):
            in_table = False
            continue
        cells = [c.strip() for c in re.split(r'(?<!\\)\|', line.strip())[1:-1]]
        if not in_table:
            in_table, header = True, cells
            continue
        if set(''.join(cells)) <= set('-: '):
            continue
        if first_header is None or header[0] == first_header:
            rows.append(cells)
    return rows


def first_cell_names(rows):
    """Return every backquoted name in the first cells of ``rows`` (``| `a`, `b` |``)."""
    names = set()
    for row in rows:
        names.update(re.findall(r'`([^`]+)`', row[0]))
    return names


def slug(heading):
    """Return GitHub's anchor of a heading text (lower case, punctuation dropped, - for space)."""
    text = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', heading.strip())  # a link: its text
    text = text.replace('`', '').lower()
    text = re.sub(r'[^\w\- ]', '', text)
    return text.replace(' ', '-')


def anchors(name):
    """Return the anchors of page ``name``'s headings (repeated ones numbered as GitHub does)."""
    found, seen = set(), {}
    for _, line in prose_lines(name):
        match = re.match(r'^#{1,6}\s+(.*?)\s*#*\s*$', line)
        if match:
            base = slug(match.group(1))
            count = seen.get(base, 0)
            seen[base] = count + 1
            found.add(base if count == 0 else f'{base}-{count}')
    return found
