"""The Foxglove layout in config/ refers to topics and fields sim_node and carp_release publish."""

import json

from geometry_msgs.msg import PointStamped, TwistStamped, Vector3Stamped
from helpers.env import CONFIG_DIR
from para2body_ros.ros import carp_release
from para2body_ros.ros.sim_node import OUTPUTS
import pytest
from sensor_msgs.msg import NavSatFix

LAYOUT = CONFIG_DIR / 'foxglove_layout.json'  # the installed copy

DROP_ZONE_TOPICS = {
    '/cargo/fix': NavSatFix,
    '/parachute/fix': NavSatFix,
    '/aircraft/fix': NavSatFix,
    '/aircraft/twist': TwistStamped,
    '/wind': Vector3Stamped,
    '/target': PointStamped,
}
"""The drop-zone outputs of sim_node with their types, whether or not ``OUTPUTS`` has them yet."""

FIXES = {'/cargo/fix', '/parachute/fix', '/aircraft/fix'}

CARP_TOPICS = {'/carp': PointStamped, '/carp/fix': NavSatFix}
"""carp_release's outputs the layout shows: its CARP, in 3D and on the map."""


@pytest.fixture(scope='module')
def layout():
    return json.loads(LAYOUT.read_text(encoding='utf-8'))


def _panels(node):
    if isinstance(node, str):
        return [node]
    return _panels(node['first']) + _panels(node['second'])


def _topic_and_fields(path):
    """Split a FoxQL path ``/a/b.f.g.@fn`` into ``('/a/b', ['f', 'g'])``."""
    topic, _, rest = path.partition('.')
    fields = []
    for part in rest.split('.') if rest else []:
        if part.startswith('@'):
            break
        fields.append(part)
    return topic, fields


def _check_fields(msg_type, fields, path):
    msg = msg_type()
    for name in fields:
        assert name in msg.get_fields_and_field_types(), f'{path}: no field {name!r}'
        msg = getattr(msg, name)
    return msg


LAYOUT_BUNDLES = 8
"""The layout shows the bundles of sticks up to this long (a single row: 5 to 8)."""


def _outputs():
    from para2body_ros.ros.publishing import bundle_outputs
    outputs = {('/' + name.lstrip('/')): msg_type for name, (msg_type, _) in {
        **OUTPUTS, **bundle_outputs(LAYOUT_BUNDLES)}.items()}
    for name, (msg_type, _) in carp_release.OUTPUTS.items():
        assert outputs.setdefault('/' + name, msg_type) is msg_type, name
    for topic, msg_type in DROP_ZONE_TOPICS.items():
        assert outputs.setdefault(topic, msg_type) is msg_type, \
            f'sim_node publishes {topic} as {outputs[topic].__name__}, not {msg_type.__name__}'
    return outputs


def _published(topic):
    outputs = _outputs()
    assert topic in outputs, f'{topic} is not published by sim_node or carp_release'
    return outputs[topic]


def test_drop_zone_topics_agree_with_the_node():
    """Once sim_node publishes a drop-zone topic, it does so with the type the layout uses."""
    _outputs()


def test_layout_tree_and_panels_match(layout):
    assert set(layout) >= {'configById', 'layout', 'globalVariables', 'userNodes',
                           'playbackConfig'}
    assert sorted(_panels(layout['layout'])) == sorted(layout['configById'])


def test_3d_panel_shows_markers_poses_and_path_on_map(layout):
    (panel,) = [c for k, c in layout['configById'].items() if k.startswith('3D!')]
    assert panel['followTf'] == 'map'
    visible = {t for t, cfg in panel['topics'].items() if cfg.get('visible')}
    assert visible >= {'/markers', '/cargo/pose', '/parachute/pose', '/cargo/path'}
    for topic in panel['topics']:
        _published(topic)


def test_plot_paths_resolve_on_the_node_types(layout):
    plotted = set()
    for key, config in layout['configById'].items():
        paths = [p['value'] for p in config.get('paths', ())]
        if 'topicPath' in config:
            paths.append(config['topicPath'])
        for path in paths:
            topic, fields = _topic_and_fields(path)
            leaf = _check_fields(_published(topic), fields, path)
            if key.startswith('Plot!'):
                plotted.add((topic, '.'.join(fields)))
                if '@norm' not in path and '@rpy' not in path:
                    assert isinstance(leaf, float), f'{path} is not a number'
    assert {('/line/tension', 'data'), ('/cargo/twist', 'twist.linear'),
            ('/parachute/twist', 'twist.linear'), ('/cargo/pose', 'pose.orientation'),
            ('/cargo/pose', 'pose.position.z'), ('/parachute/pose', 'pose.position.z'),
            ('/wind', 'vector.x'), ('/wind', 'vector.y')} <= plotted


def test_map_panel_shows_the_three_fixes(layout):
    (panel,) = [c for k, c in layout['configById'].items() if k.startswith('map!')]
    shown = set(panel['topicColors']) - set(panel['disabledTopics'])
    assert shown == FIXES | {'/carp/fix'} | {f'/bundle_{k}/cargo/fix'
                                             for k in range(1, LAYOUT_BUNDLES + 1)}
    assert panel['followTopic'] in FIXES
    for topic in set(panel['topicColors']) | set(panel['disabledTopics']):
        assert _published(topic) is NavSatFix, topic


def test_target_carp_and_landing_point_are_shown(layout):
    # The target (sim_node), the CARP and the landing point (carp_release) as points in the 3D
    # panel, the CARP also on the map; the landing point is also where the cargo's pose, path
    # and fix end (they hold at the contact point), and in both JSON panels.
    (panel,) = [c for k, c in layout['configById'].items() if k.startswith('3D!')]
    for topic in ('/target', '/carp', '/carp/landing'):
        assert panel['topics'][topic]['visible'], topic
        assert _published(topic) is PointStamped
    assert carp_release.OUTPUTS['carp/fix'][0] is CARP_TOPICS['/carp/fix']
    raw = {c['topicPath'] for k, c in layout['configById'].items() if k.startswith('RawMessages!')}
    assert raw == {'/events.data', '/carp/events.data'}


def test_every_bundle_of_a_stick_is_shown(layout):
    """A stick of up to 8 bundles: each bundle's cargo and canopy in 3D, its cargo on the map."""
    (panel,) = [c for k, c in layout['configById'].items() if k.startswith('3D!')]
    (map_panel,) = [c for k, c in layout['configById'].items() if k.startswith('map!')]
    colours = set()
    for k in range(1, LAYOUT_BUNDLES + 1):
        for body in ('cargo', 'parachute'):
            topic = f'/bundle_{k}/{body}/pose'
            assert panel['topics'][topic]['visible'], topic
        colours.add(panel['topics'][f'/bundle_{k}/cargo/pose']['color'])
        assert f'/bundle_{k}/cargo/fix' in map_panel['topicColors']
    assert len(colours) == LAYOUT_BUNDLES  # one colour each
