"""Commander's side of PX4 v1.16's external arming checks, on the host: the fake commander the
SITL arms through.

PX4 (src/modules/commander/ModeManagement.cpp and HealthAndArmingChecks/checks/externalChecks.cpp)
does, and this class does the same on the simulated clock:
  * registration (only while disarmed): a register_ext_component_request with
    register_arming_check and no mode gets a slot (at most 8) and a register_ext_component_reply
    with the request's request_id and name, success and arming_check_id (mode ids -1);
    unregister_ext_component frees the slot;
  * every UPDATE_INTERVAL_US (300 ms) while any check is registered: an arming_check_request
    with the next request_id (uint8); a reply counts if its registration is valid, its request_id
    is the current one and it is not older than 300 ms;
  * a registration that has not answered REQUEST_TIMEOUT_US (50 ms) after a request counts one
    miss; more than 3 in a row (10 right after registering) and a check without a mode is
    removed ("No response from %i, removing");
  * arming: refused while a registered check's last reply says can_arm_and_run = false (the
    arming bits cleared for all modes). A check that has not answered yet has no reply: PX4
    keeps a zeroed reply for it, so it refuses too.
Not modelled: modes and executors, health components, events, the other preflight checks.
Every reply's latency (reply.timestamp - request.timestamp) and every miss are recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

UPDATE_INTERVAL_US = 300_000
REQUEST_TIMEOUT_US = 50_000
REPLY_MAX_AGE_US = 300_000
NUM_NO_REPLY_UNTIL_UNRESPONSIVE = 3
NUM_NO_REPLY_UNTIL_UNRESPONSIVE_INIT = 10
MAX_NUM_REGISTRATIONS = 8


@dataclass
class Registration:
    name: str
    can_arm_and_run: bool = False  # PX4: a zeroed arming_check_reply until the first answer
    waiting_for_first_response: bool = True
    num_no_response: int = 0
    replies: int = 0


@dataclass
class FakeCommander:
    """Drive with update() once per tick, before the module runs (the SITL does)."""

    sitl: object  # firmware_shim.host.sitl.Px4ModuleInLoop
    armed: bool = False
    registrations: dict = field(default_factory=dict)  # registration id -> Registration
    removed: list = field(default_factory=list)  # (time_us, id, name) of checks dropped for silence
    latencies_us: list = field(default_factory=list)  # per accepted reply
    misses: int = 0
    request_id: int = 0
    _last_update_us: int = 0
    _request_time_us: int = 0
    _received: set = field(default_factory=set)
    _had_timeout: bool = False
    _gens: dict = field(default_factory=dict)

    def _new(self, topic: str):
        msg, gen = self.sitl.read(topic)
        if msg is None or gen == self._gens.get(topic, 0):
            return None
        self._gens[topic] = gen
        return msg

    def update(self) -> None:
        now = self.sitl.t_us
        self._registrations(now)
        self._replies(now)
        if self.registrations:
            missing = self._last_update_us and len(self._received) < len(self.registrations)
            if missing and now > self._request_time_us + REQUEST_TIMEOUT_US and not self._had_timeout:
                self._had_timeout = True
                for rid in [r for r in self.registrations if r not in self._received]:
                    reg = self.registrations[rid]
                    self.misses += 1
                    reg.num_no_response += 1
                    limit = (
                        NUM_NO_REPLY_UNTIL_UNRESPONSIVE_INIT
                        if reg.waiting_for_first_response
                        else NUM_NO_REPLY_UNTIL_UNRESPONSIVE
                    )
                    if reg.num_no_response > limit:  # a check without a mode: removed at once
                        del self.registrations[rid]
                        self.removed.append((now, rid, reg.name))
            if self.registrations and now > self._last_update_us + UPDATE_INTERVAL_US:
                self._received = set()
                self._last_update_us = self._request_time_us = now
                self._had_timeout = False
                self.request_id = (self.request_id + 1) % 256
                self.sitl.publish("arming_check_request", request_id=self.request_id)

    def _registrations(self, now: int) -> None:
        req = self._new("register_ext_component_request")
        if req is not None:
            name = self.sitl.ffi.string(req.name).decode()
            ok = not self.armed and bool(req.register_arming_check) and not req.register_mode
            free = [i for i in range(MAX_NUM_REGISTRATIONS) if i not in self.registrations]
            ok = ok and bool(free)
            if ok:
                self.registrations[free[0]] = Registration(name)
            self.sitl.publish(
                "register_ext_component_reply",
                request_id=req.request_id,
                name=self.sitl.ffi.string(req.name),
                px4_ros2_api_version=1,
                success=ok,
                arming_check_id=free[0] if ok else -1,
                mode_id=-1,
                mode_executor_id=-1,
            )
        un = self._new("unregister_ext_component")
        if un is not None and un.arming_check_id in self.registrations and un.mode_id == -1:
            del self.registrations[un.arming_check_id]

    def _replies(self, now: int) -> None:
        rep = self._new("arming_check_reply")
        if rep is None:
            return
        reg = self.registrations.get(rep.registration_id)
        fresh = now <= rep.timestamp + REPLY_MAX_AGE_US
        if reg is not None and fresh and rep.request_id == self.request_id:
            self._received.add(rep.registration_id)
            reg.num_no_response = 0
            reg.waiting_for_first_response = False
            reg.can_arm_and_run = bool(rep.can_arm_and_run)
            reg.replies += 1
            self.latencies_us.append(int(rep.timestamp) - self._request_time_us)

    def arming_refusal(self) -> str | None:
        """Why commander refuses to arm now (None: it arms)."""
        no = [f"{r.name} (id {i})" for i, r in sorted(self.registrations.items()) if not r.can_arm_and_run]
        return f"arming check failed: {', '.join(no)}" if no else None
