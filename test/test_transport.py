"""tspfl_ros.transport: the environment a loop process sets up before
rclpy.init so that its participant sends over UDPv4 alone, with the user's
discovery range kept. Plain dictionaries here (no rclpy); that the
controller started this way is reached over DDS, and on the loopback
only, is tested in test_controller_node.py."""

import xml.etree.ElementTree as ET

import pytest

from tspfl_ros import transport

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def run(env, tmp_path):
    env = dict(env)
    saved, said = transport.udp_only(env, folder=tmp_path)
    return env, saved, said


def test_localhost_becomes_a_udp_profile_on_the_loopback(tmp_path):
    before = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '5'}
    env, saved, said = run(before, tmp_path)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert 'FASTDDS_BUILTIN_TRANSPORTS' not in env
    root = ET.parse(env[transport.PROFILES]).getroot()
    (desc,) = root.findall('f:transport_descriptors/f:transport_descriptor', NS)
    assert desc.find('f:type', NS).text == 'UDPv4'
    assert [a.text for a in desc.findall('f:interfaceWhiteList/f:address', NS)] \
        == ['127.0.0.1']
    (part,) = root.findall('f:participant', NS)
    assert part.get('is_default_profile') == 'true'
    rtps = part.find('f:rtps', NS)
    assert rtps.find('f:useBuiltinTransports', NS).text == 'false'
    peers = rtps.findall('f:builtin/f:initialPeersList/f:locator/f:udpv4/f:address', NS)
    assert [p.text for p in peers] == ['127.0.0.1']
    # no multicast: a unicast metatraffic locator and no multicast list
    assert rtps.find('f:builtin/f:metatrafficUnicastLocatorList', NS) is not None
    assert rtps.find('f:builtin/f:metatrafficMulticastLocatorList', NS) is None
    assert 'UDPv4' in said and '127.0.0.1' in said
    # the helpers' environment is the user's again
    assert transport.restored(env, saved) == before


def test_static_peers_join_the_initial_peers_and_a_bad_one_is_named(tmp_path):
    env, _, _ = run({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                     'ROS_STATIC_PEERS': '10.0.0.7; 127.0.0.1'}, tmp_path)
    root = ET.parse(env[transport.PROFILES]).getroot()
    peers = root.findall('.//f:initialPeersList/f:locator/f:udpv4/f:address', NS)
    assert [p.text for p in peers] == ['127.0.0.1', '10.0.0.7', '127.0.0.1']
    with pytest.raises(ValueError, match=r"ROS_STATIC_PEERS: cannot resolve "
                                         r"'no-such-host\.invalid'"):
        run({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
             'ROS_STATIC_PEERS': 'no-such-host.invalid'}, tmp_path)


@pytest.mark.parametrize('wanted', [None, 'SUBNET', 'SYSTEM_DEFAULT'])
def test_other_ranges_keep_fast_dds_defaults_but_udp_only(tmp_path, wanted):
    before = {} if wanted is None else {'ROS_AUTOMATIC_DISCOVERY_RANGE': wanted}
    env, saved, said = run(before, tmp_path)
    assert env['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'
    assert env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == before.get(
        'ROS_AUTOMATIC_DISCOVERY_RANGE')
    assert transport.PROFILES not in env
    assert transport.restored(env, saved) == before


def test_the_deprecated_localhost_only_counts_as_localhost(tmp_path):
    env, _, _ = run({'ROS_LOCALHOST_ONLY': '1'}, tmp_path)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert transport.PROFILES in env


@pytest.mark.parametrize('given', [
    {'TSPFL_DDS_TRANSPORT': 'default'},
    {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'},
    {'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'},
    {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'},
    {'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'},
])
def test_left_alone_where_the_user_chose_or_nothing_is_sent(tmp_path, given):
    before = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', **given}
    env, saved, said = run(before, tmp_path)
    assert env == before and saved == {}
    assert said.startswith('DDS transport:')


def test_a_bad_switch_is_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="TSPFL_DDS_TRANSPORT: 'udp' or "
                                         "'default', got 'shm'"):
        run({'TSPFL_DDS_TRANSPORT': 'shm'}, tmp_path)


def test_the_profile_is_written_once_per_content(tmp_path):
    a = transport.write_profile('<a/>', tmp_path)
    first = a.stat()
    b = transport.write_profile('<a/>', tmp_path)
    # the same content: the file is left as it was, not written again
    assert (b.stat().st_ino, b.stat().st_mtime_ns) == (first.st_ino, first.st_mtime_ns)
    c = transport.write_profile('<b/>', tmp_path)
    assert a == b != c and a.read_text() == '<a/>'
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({a.name, c.name})


def test_by_default_the_profile_goes_to_this_users_folder(monkeypatch, tmp_path):
    monkeypatch.setattr(transport.tempfile, 'gettempdir', lambda: str(tmp_path))
    path = transport.write_profile('<c/>')
    assert path.parent == tmp_path / f'tspfl-{transport.os.getuid()}'
    assert (path.parent.stat().st_mode & 0o777) == 0o700
