"""The DDS transport of a process whose loop must not wait (no rclpy).

Jazzy's rmw_fastrtps publishes synchronously: a write is sent in the
thread that publishes, under a lock that all sends of the participant
share. Fast DDS's shared-memory transport, the first time it sends to a
participant that has just joined, opens that participant's port and
checks its health, waiting up to 1 s for the port's listener, under that
lock. A control loop that publishes meanwhile stalls, and a peer that
times out its commands goes to zero torque (docs/faults.md has the
figures). Over UDPv4 on the loopback there is no such wait.

``udp_only(environ)``, called before ``rclpy.init``, makes this process's
participant use UDPv4 alone and keeps the discovery range the user chose
(``ROS_AUTOMATIC_DISCOVERY_RANGE``):

- LOCALHOST: rmw_fastrtps would add its shared-memory transport whatever
  Fast DDS is told, so the range is handed to Fast DDS itself
  (SYSTEM_DEFAULT) with an XML profile that says what LOCALHOST means:
  UDPv4 on 127.0.0.1 only, 127.0.0.1 (and ``ROS_STATIC_PEERS``) as the
  initial peers, no multicast;
- SUBNET, SYSTEM_DEFAULT or unset: Fast DDS's built-in transports, UDPv4
  only (``FASTDDS_BUILTIN_TRANSPORTS``);
- OFF: nothing to discover, left alone.

Nothing is changed when the user configures Fast DDS already (a profiles
file, ``FASTDDS_BUILTIN_TRANSPORTS``), when the middleware is not Fast
DDS, or when ``TSPFL_DDS_TRANSPORT=default``. It returns the previous
values of what it set, so that helper processes (the plan relay, which
moves large plans) can be started with the user's environment.
"""

from __future__ import annotations

import hashlib
import ipaddress
import os
import socket
import tempfile
from pathlib import Path
from typing import Dict, MutableMapping, Optional, Tuple

#: the environment variable that turns this off ('default') or on ('udp')
SWITCH = 'TSPFL_DDS_TRANSPORT'
PROFILES = 'FASTRTPS_DEFAULT_PROFILES_FILE'
RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
BUILTIN = 'FASTDDS_BUILTIN_TRANSPORTS'
FAST_DDS = ('rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')
#: participants on one host that LOCALHOST discovery reaches (rmw_fastrtps's
#: own figure)
LOCAL_PEERS = 32


def localhost_profile(static_peers=()) -> str:
    """A Fast DDS XML profile: UDPv4 on the loopback alone, discovery by
    unicast to 127.0.0.1 and ``static_peers`` (IPv4 addresses)."""
    peers = ''.join(
        f'<locator><udpv4><address>{a}</address></udpv4></locator>'
        for a in ('127.0.0.1', *static_peers))
    return f'''<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>tspfl_udp_localhost</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <maxInitialPeersRange>{LOCAL_PEERS}</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="tspfl_udp_localhost" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports><transport_id>tspfl_udp_localhost</transport_id></userTransports>
      <builtin>
        <metatrafficUnicastLocatorList><locator><udpv4/></locator></metatrafficUnicastLocatorList>
        <initialPeersList>{peers}</initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
'''


def static_peer_addresses(text: str) -> Tuple[str, ...]:
    """``ROS_STATIC_PEERS`` (';'-separated names or IPv4 addresses) as
    IPv4 addresses. Raises ValueError naming a peer that does not resolve."""
    out = []
    for peer in (p.strip() for p in text.split(';')):
        if not peer:
            continue
        try:
            out.append(str(ipaddress.IPv4Address(peer)))
        except ValueError:
            try:
                out.append(socket.gethostbyname(peer))
            except OSError as exc:
                raise ValueError(f'ROS_STATIC_PEERS: cannot resolve '
                                 f'{peer!r}: {exc}') from None
    return tuple(out)


def write_profile(text: str, folder: Optional[Path] = None) -> Path:
    """``text`` in a file named by its hash (written once, atomically), in
    ``folder`` (default: this user's folder in the temporary directory)."""
    if folder is None:
        folder = Path(tempfile.gettempdir()) / f'tspfl-{os.getuid()}'
        folder.mkdir(mode=0o700, exist_ok=True)
    folder = Path(folder)
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    path = folder / f'tspfl-fastdds-udp-{digest}.xml'
    if not path.exists() or path.read_text() != text:
        fd, tmp = tempfile.mkstemp(dir=folder, suffix='.xml')
        with os.fdopen(fd, 'w') as f:
            f.write(text)
        os.replace(tmp, path)
    return path


def udp_only(environ: MutableMapping[str, str] = os.environ,
             folder: Optional[Path] = None
             ) -> Tuple[Dict[str, Optional[str]], str]:
    """Set ``environ`` as the module docstring says. Returns (the previous
    value of every variable it set, None where unset; a sentence saying
    what it did, for the log)."""
    switch = environ.get(SWITCH, 'udp')
    if switch == 'default':
        return {}, f'DDS transport: the middleware\'s ({SWITCH}=default)'
    if switch != 'udp':
        raise ValueError(f"{SWITCH}: 'udp' or 'default', got {switch!r}")
    rmw = environ.get('RMW_IMPLEMENTATION', '') or FAST_DDS[0]
    if rmw not in FAST_DDS:
        return {}, f'DDS transport: {rmw}\'s own'
    for key in (PROFILES, 'FASTDDS_DEFAULT_PROFILES_FILE', BUILTIN):
        if environ.get(key):
            return {}, f'DDS transport: as {key} configures it'
    wanted = environ.get(RANGE, '') or 'SUBNET'
    if environ.get('ROS_LOCALHOST_ONLY') == '1':
        wanted = 'LOCALHOST'
    if wanted == 'OFF':
        return {}, 'DDS transport: left alone (discovery is off)'
    saved: Dict[str, Optional[str]] = {}

    def put(key, value):
        saved.setdefault(key, environ.get(key))
        environ[key] = value

    if wanted == 'LOCALHOST':
        peers = static_peer_addresses(environ.get('ROS_STATIC_PEERS', ''))
        put(PROFILES, str(write_profile(localhost_profile(peers), folder)))
        put(RANGE, 'SYSTEM_DEFAULT')
        return saved, ('DDS transport: UDPv4 alone on 127.0.0.1 (localhost '
                       'discovery; no shared memory, whose port checks can '
                       'hold up a publish)')
    put(BUILTIN, 'UDPv4')
    return saved, ('DDS transport: UDPv4 alone (no shared memory, whose port '
                   'checks can hold up a publish)')


def restored(environ: MutableMapping[str, str],
             saved: Dict[str, Optional[str]]) -> Dict[str, str]:
    """A copy of ``environ`` with ``saved`` (from :func:`udp_only`) put
    back: the environment the user started the process with."""
    env = dict(environ)
    for key, value in saved.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env
