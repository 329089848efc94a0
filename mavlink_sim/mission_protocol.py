"""PX4's side of the MAVLink mission protocol as a pure state machine (like h11).

Feed it decoded messages with the sender and the link clock; it returns messages to send and
events. It owns no socket and no clock. Behaviour follows PX4's mission manager: the first
request of a link is a legacy MISSION_REQUEST until the partner shows it speaks the _INT
variant; out-of-sequence items are ignored and the expected one re-requested every 250 ms;
a transfer silent for 5 s is abandoned; a failed upload never touches the stored plan.
"""

from __future__ import annotations

import enum
from collections.abc import Callable

import structlog

from mavlink_sim.dialect import MAVLinkMessage, mavlink
from mavlink_sim.events import (
    CRITICAL,
    INFO,
    Event,
    MissionCurrentRequested,
    MissionReplaced,
    StatusText,
)
from mavlink_sim.geofence import areas_from_items
from mavlink_sim.mission import MAX_ITEMS, Mission, MissionItem, check_item, mission_crc

M = mavlink
log = structlog.get_logger()

RETRY_TIMEOUT_S = 0.25
PROTOCOL_TIMEOUT_S = 5.0
MISSION_PLANNER_COMPID = M.MAV_COMP_ID_MISSIONPLANNER

Output = MAVLinkMessage | Event


class State(enum.Enum):
    IDLE = "idle"
    RECEIVING = "receiving"
    SENDING = "sending"


class MissionProtocol:
    """Upload, download, clear and set-current for missions, fences and rally points."""

    def __init__(self, sysid: int, compid: int = M.MAV_COMP_ID_AUTOPILOT1) -> None:
        self.sysid = sysid
        self.compid = compid
        self.plans: dict[int, Mission] = {t: Mission() for t in MAX_ITEMS}
        self.state = State.IDLE
        self.int_mode = False
        self.partner: tuple[int, int] = (0, 0)
        self.transfer_type = M.MAV_MISSION_TYPE_MISSION
        self.transfer_seq = 0
        self.transfer_count = 0
        self._received: list[MissionItem] = []
        self._current_flag = -1
        self._upload_done = False
        self._last_sent = 0.0
        self._last_recv = 0.0
        self._handlers: dict[
            str, Callable[[MAVLinkMessage, tuple[int, int], float], list[Output]]
        ] = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM": self._on_item,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST": self._on_request,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
        }

    @property
    def mission(self) -> Mission:
        return self.plans[M.MAV_MISSION_TYPE_MISSION]

    def handles(self, msg_type: str) -> bool:
        return msg_type in self._handlers

    def handle(self, msg: MAVLinkMessage, sender: tuple[int, int], now: float) -> list[Output]:
        """Process one mission-protocol message from `sender` (sysid, compid) at link time `now`."""
        handler = self._handlers.get(msg.get_type())
        if handler is None or not self._addressed_to_us(msg):
            return []
        if msg.get_type() == "MISSION_ITEM_INT" or msg.get_type() == "MISSION_REQUEST_INT":
            self.int_mode = True
        elif msg.get_type() in ("MISSION_ITEM", "MISSION_REQUEST"):
            self.int_mode = False
        return handler(msg, sender, now)

    def tick(self, now: float) -> list[Output]:
        """Retries and timeouts of a transfer in progress."""
        if self.state is State.IDLE:
            return []
        if now - self._last_recv > PROTOCOL_TIMEOUT_S:
            log.warning("mission_transfer_timeout", state=self.state.value, seq=self.transfer_seq)
            self._go_idle()
            return [StatusText(CRITICAL, "Operation timeout")]
        if self.state is State.RECEIVING and now - self._last_sent > RETRY_TIMEOUT_S:
            return [self._request(now)]
        return []

    def set_current(self, seq: int) -> None:
        """Record the navigator's current item so downloads flag it."""
        plan = self.mission
        if 0 <= seq < plan.count:
            self.plans[M.MAV_MISSION_TYPE_MISSION] = Mission(plan.items, seq, plan.crc)

    # --- upload -------------------------------------------------------------------------

    def _on_count(self, msg: MAVLinkMessage, sender: tuple[int, int], now: float) -> list[Output]:
        mission_type = getattr(msg, "mission_type", 0)
        if self.state is State.RECEIVING:
            self._last_recv = now
            if sender != self.partner:
                return [self._ack(sender, M.MAV_MISSION_ERROR, mission_type)]
            if self.transfer_seq == 0:
                return [self._request(now)]  # our first request was lost: ask again
            return [
                StatusText(CRITICAL, "WPM: REJ. CMD: Busy"),
                self._ack(self.partner, M.MAV_MISSION_ERROR, self.transfer_type),
            ]
        if self.state is State.SENDING:
            return [
                StatusText(CRITICAL, "WPM: IGN MISSION_COUNT: Busy"),
                self._ack(sender, M.MAV_MISSION_ERROR, mission_type),
            ]
        self._last_recv = now
        if mission_type not in MAX_ITEMS:
            return [self._ack(sender, M.MAV_MISSION_INVALID, mission_type)]
        if msg.count > MAX_ITEMS[mission_type]:
            log.warning("mission_upload_rejected", reason="too many items", count=msg.count)
            return [self._ack(sender, M.MAV_MISSION_NO_SPACE, mission_type)]
        if msg.count == 0:
            self.plans[mission_type] = Mission()
            return [
                self._ack(sender, M.MAV_MISSION_ACCEPTED, mission_type),
                MissionReplaced(mission_type, 0),
            ]
        self.state = State.RECEIVING
        self.partner = sender
        self.transfer_type = mission_type
        self.transfer_seq = 0
        self.transfer_count = msg.count
        self._received = []
        self._current_flag = -1
        self._upload_done = False
        return [self._request(now)]

    def _on_item(self, msg: MAVLinkMessage, sender: tuple[int, int], now: float) -> list[Output]:
        if sender != self.partner or self.state is State.IDLE:
            repeat_of_last = msg.seq + 1 == self.transfer_seq and self._upload_done
            if self.state is State.IDLE and sender == self.partner and repeat_of_last:
                # The partner missed our final ACK and repeats the last item.
                return [self._ack(sender, M.MAV_MISSION_ACCEPTED, self.transfer_type)]
            log.warning("mission_item_rejected", reason="no transfer", seq=msg.seq)
            return [
                StatusText(CRITICAL, "IGN MISSION_ITEM: No transfer"),
                self._ack(sender, M.MAV_MISSION_ERROR, getattr(msg, "mission_type", 0)),
            ]
        if getattr(msg, "mission_type", 0) != self.transfer_type:
            return [self._ack(sender, M.MAV_MISSION_ERROR, self.transfer_type)]
        if self.state is State.SENDING:
            return [
                StatusText(CRITICAL, "IGN MISSION_ITEM: Busy"),
                self._ack(sender, M.MAV_MISSION_ERROR, self.transfer_type),
            ]
        self._last_recv = now
        if msg.seq != self.transfer_seq:
            log.warning(
                "mission_item_ignored",
                reason="out of sequence",
                seq=msg.seq,
                expected=self.transfer_seq,
            )
            return []
        item = MissionItem.from_message(msg)
        result = check_item(item, self.transfer_type, self.transfer_count)
        if result != M.MAV_MISSION_ACCEPTED:
            log.warning(
                "mission_item_rejected",
                reason="invalid item",
                seq=msg.seq,
                command=item.command,
                frame=item.frame,
                result=result,
            )
            self._go_idle()
            return [
                StatusText(CRITICAL, "IGN MISSION_ITEM: Invalid item"),
                self._ack(sender, result, self.transfer_type),
            ]
        self._received.append(item)
        if item.current:
            self._current_flag = item.seq
        self.transfer_seq += 1
        if self.transfer_seq < self.transfer_count:
            return [self._request(now)]
        items = tuple(self._received)
        if self.transfer_type == M.MAV_MISSION_TYPE_FENCE:
            try:
                areas_from_items(items)
            except ValueError as exc:
                log.warning("fence_upload_rejected", reason=str(exc))
                self._go_idle()
                return [
                    StatusText(CRITICAL, "Geofence: invalid polygon"),
                    self._ack(sender, M.MAV_MISSION_ERROR, M.MAV_MISSION_TYPE_FENCE),
                ]
        start = max(self._current_flag, 0)
        self.plans[self.transfer_type] = Mission(items, start, mission_crc(items))
        mission_type = self.transfer_type
        self._go_idle()
        self._upload_done = True
        log.info("plan_stored", mission_type=mission_type, items=len(items))
        return [
            self._ack(sender, M.MAV_MISSION_ACCEPTED, mission_type),
            MissionReplaced(mission_type, start),
        ]

    def _request(self, now: float) -> MAVLinkMessage:
        self._last_sent = now
        cls = (
            M.MAVLink_mission_request_int_message
            if self.int_mode
            else M.MAVLink_mission_request_message
        )
        return cls(self.partner[0], self.partner[1], self.transfer_seq, self.transfer_type)

    # --- download -----------------------------------------------------------------------

    def _on_request_list(
        self, msg: MAVLinkMessage, sender: tuple[int, int], now: float
    ) -> list[Output]:
        mission_type = getattr(msg, "mission_type", 0)
        if self.state is State.SENDING and self.transfer_seq == self.transfer_count:
            self._go_idle()  # a finished download whose ACK was lost
        busy_elsewhere = self.state is State.SENDING and (
            sender != self.partner or mission_type != self.transfer_type
        )
        if self.state is State.RECEIVING or busy_elsewhere:
            return [StatusText(INFO, "Mission download request ignored, already active")]
        if mission_type not in MAX_ITEMS:
            return [self._ack(sender, M.MAV_MISSION_INVALID, mission_type)]
        self._last_recv = now
        plan = self.plans[mission_type]
        self.partner = sender
        self.transfer_type = mission_type
        self.transfer_seq = 0
        self.transfer_count = plan.count
        self.state = State.SENDING if plan.count else State.IDLE
        return [M.MAVLink_mission_count_message(sender[0], sender[1], plan.count, mission_type)]

    def _on_request(self, msg: MAVLinkMessage, sender: tuple[int, int], now: float) -> list[Output]:
        if self.state is not State.SENDING:
            if self.state is State.RECEIVING:
                return [StatusText(CRITICAL, "WPM: REJ. CMD: Busy")]
            return []  # PX4 ignores stray requests silently (buggy OSDs send them)
        if sender != self.partner:
            return [StatusText(CRITICAL, "WPM: REJ. CMD: partner id mismatch")]
        if getattr(msg, "mission_type", 0) != self.transfer_type:
            return []
        self._last_recv = now
        if msg.seq == self.transfer_seq and self.transfer_seq < self.transfer_count:
            self.transfer_seq += 1
        elif msg.seq != self.transfer_seq - 1:
            log.warning(
                "mission_request_rejected",
                reason="unexpected seq",
                seq=msg.seq,
                expected=self.transfer_seq,
            )
            self._go_idle()
            return [
                self._ack(sender, M.MAV_MISSION_ERROR, self.transfer_type),
                StatusText(CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected"),
            ]
        plan = self.plans[self.transfer_type]
        item = plan.items[msg.seq]
        return [item.to_message(sender, int_mode=self.int_mode, current_seq=plan.current)]

    # --- acks, clear, set current -------------------------------------------------------

    def _on_ack(self, msg: MAVLinkMessage, sender: tuple[int, int], now: float) -> list[Output]:
        if sender != self.partner:
            if self.state is not State.IDLE:
                return [StatusText(CRITICAL, "REJ. WP CMD: partner id mismatch")]
            return []
        if self.state is State.SENDING and getattr(msg, "mission_type", 0) == self.transfer_type:
            self._go_idle()
        elif self.state is State.RECEIVING:
            self._last_recv = now
            if msg.type == M.MAV_MISSION_UNSUPPORTED:
                self.int_mode = not self.int_mode  # the partner wants the other variant
                return [self._request(now)]
            if msg.type == M.MAV_MISSION_OPERATION_CANCELLED:
                self._go_idle()
        return []

    def _on_clear_all(
        self, msg: MAVLinkMessage, sender: tuple[int, int], now: float
    ) -> list[Output]:
        mission_type = getattr(msg, "mission_type", 0)
        if self.state is not State.IDLE:
            return [StatusText(CRITICAL, "WPM: IGN CLEAR CMD: Busy")]
        types = list(MAX_ITEMS) if mission_type == M.MAV_MISSION_TYPE_ALL else [mission_type]
        if any(t not in MAX_ITEMS for t in types):
            return [self._ack(sender, M.MAV_MISSION_ERROR, mission_type)]
        out: list[Output] = [self._ack(sender, M.MAV_MISSION_ACCEPTED, mission_type)]
        for t in types:
            self.plans[t] = Mission()
            out.append(MissionReplaced(t, 0))
        return out

    def _on_set_current(
        self, msg: MAVLinkMessage, sender: tuple[int, int], now: float
    ) -> list[Output]:
        if self.state is not State.IDLE:
            return [StatusText(CRITICAL, "WPM: IGN WP CURR CMD: Busy")]
        if msg.seq >= self.mission.count:
            log.warning("mission_set_current_rejected", seq=msg.seq, count=self.mission.count)
            return [StatusText(CRITICAL, "WPM: WP CURR CMD: Not in list")]
        return [MissionCurrentRequested(msg.seq)]

    # --- helpers ------------------------------------------------------------------------

    def _addressed_to_us(self, msg: MAVLinkMessage) -> bool:
        return msg.target_system == self.sysid and msg.target_component in (
            self.compid,
            MISSION_PLANNER_COMPID,
            0,
        )

    def _ack(self, target: tuple[int, int], result: int, mission_type: int) -> MAVLinkMessage:
        return M.MAVLink_mission_ack_message(target[0], target[1], result, mission_type)

    def _go_idle(self) -> None:
        self.state = State.IDLE
        self._received = []
        self._upload_done = False
