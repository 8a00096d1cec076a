"""Client side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html):
upload and download item lists, as QGroundControl / MAVProxy do.

Shared by `upload_mission`, `download_mission`, `roboboat-rehearse` and the tests, so
there is one client implementation. Timeouts and retries follow the protocol's
(1.5 s per reply, 5 retries: the message we sent last is re-sent).
"""

from __future__ import annotations

from collections.abc import Sequence

from autopilot.mavlink.mission_store import MISSION, MissionItem, mission_result_name
from gcs_scripts.connection import GcsError, Link, M

REPLY_TIMEOUT_S = 1.5
MAX_RETRIES = 5


def _to_us(link: Link):
    me = (link.conn.source_system, link.conn.source_component)
    return lambda m: (m.target_system, m.target_component) in (me, (me[0], 0))


def upload_items(link: Link, items: Sequence[MissionItem], mission_type: int = MISSION) -> int:
    """Upload `items` (item 0 = home); returns the count. Raises GcsError with the
    vehicle's MAV_MISSION_RESULT (and STATUSTEXT reason) on refusal or silence."""
    items = [it.with_seq(i) for i, it in enumerate(items)]
    since = len(link.statustext)
    mav = link.conn.mav
    last_sent = M.MAVLink_mission_count_message(link.target_system, link.target_component,
                                                len(items), mission_type)
    mav.send(last_sent)
    retries = 0
    for_us = _to_us(link)
    while True:
        msg = link.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                        REPLY_TIMEOUT_S, for_us)
        if msg is None:
            if retries >= MAX_RETRIES:
                raise GcsError(f"mission upload: no reply after {retries + 1} tries "
                               f"(last sent {last_sent.get_type()})")
            retries += 1
            mav.send(last_sent)
            continue
        retries = 0
        if msg.get_type() == "MISSION_ACK":
            if msg.type == M.MAV_MISSION_ACCEPTED:
                return len(items)
            link.recv("STATUSTEXT", 0.2)
            why = "; ".join(s.text for s in link.statustext[since:])
            raise GcsError(f"mission upload refused: {mission_result_name(msg.type)}"
                           + (f" ({why})" if why else ""))
        seq = int(msg.seq)
        if not 0 <= seq < len(items):
            raise GcsError(f"mission upload: vehicle asked for item {seq} of {len(items)}")
        item = items[seq]
        last_sent = (item.to_message_float if msg.get_type() == "MISSION_REQUEST"
                     else item.to_message_int)(link.target_system, link.target_component)
        mav.send(last_sent)


def download_items(link: Link, mission_type: int = MISSION) -> list[MissionItem]:
    """Download the vehicle's list (item 0 = home, as ArduPilot returns it)."""
    mav = link.conn.mav
    for_us = _to_us(link)

    def ask(send, kind: str, what: str, pred=lambda m: True):
        for _ in range(MAX_RETRIES + 1):
            send()
            msg = link.recv(kind, REPLY_TIMEOUT_S, lambda m: for_us(m) and pred(m))
            if msg is not None:
                return msg
        raise GcsError(f"mission download: no {kind} for {what} after "
                       f"{MAX_RETRIES + 1} tries")

    count = ask(lambda: mav.mission_request_list_send(link.target_system,
                                                      link.target_component, mission_type),
                "MISSION_COUNT", "MISSION_REQUEST_LIST").count
    items = []
    for seq in range(count):
        msg = ask(lambda s=seq: mav.mission_request_int_send(
            link.target_system, link.target_component, s, mission_type),
            "MISSION_ITEM_INT", f"item {seq}", lambda m, s=seq: m.seq == s)
        items.append(MissionItem.from_message(msg))
    mav.mission_ack_send(link.target_system, link.target_component, M.MAV_MISSION_ACCEPTED,
                         mission_type)
    return items
