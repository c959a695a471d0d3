#!/usr/bin/env python3
"""A transparent UDP relay between one plant vehicle and its agent that decodes every frame with
pymavlink (MAVLink 2, common dialect, CRC checked) and can play a vehicle that breaks the rules.

    vehicle --UDP--> [--listen HOST:PORT]  tap  [ephemeral socket] --UDP--> agent (--agent)
    vehicle <------- (learned address) ---  tap  <------ replies on the ephemeral socket

Modes (--mode):
  pass             forward both ways untouched.
  refuse-offboard  an agent COMMAND_LONG DO_SET_MODE to OFFBOARD is not forwarded: the tap
                   answers COMMAND_ACK(176, DENIED) itself, as the vehicle (its heartbeat's
                   sysid/compid). All else is forwarded.
  silent           from --after s past the first armed-OFFBOARD vehicle heartbeat, nothing from
                   the vehicle reaches the agent; the agent still reaches the vehicle.
  leave-offboard   at --after s past that heartbeat, the tap (as a ground station, 255/190) sends
                   the vehicle DO_SET_MODE POSCTL, again every 0.5 s until the vehicle's
                   heartbeat shows POSCTL. All else is forwarded.

Runs until SIGTERM/SIGINT or --seconds, then writes --out (JSON) and exits 0.
"""

import argparse
import json
import os
import select
import signal
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav2  # noqa: E402

MAIN_POSCTL, MAIN_OFFBOARD = 3, 6
GCS_SYSID, GCS_COMPID = 255, 190
RESEND_S = 0.5

SETPOINT_FIELDS = ("time_boot_ms", "target_system", "target_component", "coordinate_frame",
                   "type_mask", "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw",
                   "yaw_rate")


def hostport(text):
    host, _, port = text.rpartition(":")
    return (host or "127.0.0.1", int(port))


def main_mode(custom_mode):
    return (custom_mode >> 16) & 0xFF


class Side:
    """Decoding statistics and records of what one side sent."""

    def __init__(self):
        self.frames = 0
        self.bad_crc = 0
        self.unparsed_bytes = 0
        self.by_msg = {}
        self.versions = set()
        self.sysids = set()
        self.compids = set()
        self.errors = {}
        self.dropped = 0

    def decode(self, data):
        """Parse one datagram; return [(msg, raw bytes)] of the frames that decoded."""
        parser = mav2.MAVLink(None)  # one per datagram: a frame never spans datagrams
        parser.robust_parsing = True
        out = []
        for msg in parser.parse_buffer(data) or []:
            raw = bytes(msg.get_msgbuf())
            if msg.get_type() == "BAD_DATA":
                reason = str(msg.reason)
                if "CRC" in reason:
                    self.bad_crc += 1
                else:
                    self.unparsed_bytes += len(raw)
                key = reason.split(" in msgID")[0].split(". Got")[0]
                self.errors[key] = self.errors.get(key, 0) + 1
                out.append((None, raw))
                continue
            self.frames += 1
            name = msg.get_type()
            self.by_msg[name] = self.by_msg.get(name, 0) + 1
            self.versions.add(2 if raw[0] == mav2.PROTOCOL_MARKER_V2 else 1)
            self.sysids.add(msg.get_srcSystem())
            self.compids.add(msg.get_srcComponent())
            out.append((msg, raw))
        left = parser.buf_len()
        if left:  # a truncated frame at the end of the datagram
            self.unparsed_bytes += left
            self.errors["truncated"] = self.errors.get("truncated", 0) + 1
        return out

    def summary(self):
        return {"frames": self.frames, "bad_crc": self.bad_crc,
                "unparsed_bytes": self.unparsed_bytes, "by_msg": dict(sorted(self.by_msg.items())),
                "mavlink_version": sorted(self.versions), "sysids": sorted(self.sysids),
                "compids": sorted(self.compids), "errors": self.errors,
                "dropped_by_tap": self.dropped}


class Tap:
    def __init__(self, args):
        self.args = args
        self.listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.listen.bind(hostport(args.listen))
        self.agent_addr = hostport(args.agent)
        self.to_agent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.to_agent.bind((self.agent_addr[0], 0))
        self.vehicle_addr = None
        self.agent = Side()
        self.vehicle = Side()
        self.setpoints = []
        self.commands = []
        self.heartbeats = []
        self.last_heartbeat = None
        self.acks = []
        self.injected = []
        self.vehicle_ids = None  # (sysid, compid) from the vehicle's heartbeat header
        self.offboard_armed_at = None  # wall time of the first armed-OFFBOARD heartbeat
        self.violation_at = None
        self.posctl_seen = False
        self.next_posctl = None
        self.tap_seq = 0

    def trigger_time(self):
        if self.offboard_armed_at is None:
            return None
        return self.offboard_armed_at + self.args.after

    def pack(self, msg, sysid, compid):
        packer = mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        packer.seq = self.tap_seq
        self.tap_seq = (self.tap_seq + 1) % 256
        return bytes(msg.pack(packer))

    # -- agent -> vehicle
    def from_agent(self, data):
        now = time.time()
        keep = []
        changed = False
        for msg, raw in self.agent.decode(data):
            name = msg.get_type() if msg is not None else None
            if name == "SET_POSITION_TARGET_LOCAL_NED":
                rec = {"t": now}
                rec.update({f: getattr(msg, f) for f in SETPOINT_FIELDS})
                self.setpoints.append(rec)
            elif name in ("COMMAND_LONG", "COMMAND_INT"):
                if name == "COMMAND_LONG":
                    params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                              msg.param6, msg.param7]
                else:
                    params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y,
                              msg.z]
                self.commands.append({"t": now, "kind": name, "command": msg.command,
                                      "params": params, "target_system": msg.target_system,
                                      "target_component": msg.target_component})
                if (self.args.mode == "refuse-offboard" and name == "COMMAND_LONG"
                        and msg.command == mav2.MAV_CMD_DO_SET_MODE
                        and int(msg.param2) == MAIN_OFFBOARD):
                    self.refuse(msg, now)
                    self.agent.dropped += 1
                    changed = True
                    continue
            keep.append(raw)
        if self.vehicle_addr is None:
            return  # nowhere to send yet
        out = data if not changed else b"".join(keep)
        if out:
            self.listen.sendto(out, self.vehicle_addr)

    def refuse(self, msg, now):
        sysid, compid = self.vehicle_ids or (msg.target_system, msg.target_component)
        ack = mav2.MAVLink_command_ack_message(
            mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_RESULT_DENIED, 0, 0,
            msg.get_srcSystem(), msg.get_srcComponent())
        self.to_agent.sendto(self.pack(ack, sysid, compid), self.agent_addr)
        self.injected.append({"t": now, "to": "agent", "msg": "COMMAND_ACK", "command": 176,
                              "result": mav2.MAV_RESULT_DENIED, "as": [sysid, compid]})
        if self.violation_at is None:
            self.violation_at = now
        print(f"tap: refused DO_SET_MODE OFFBOARD from {msg.get_srcSystem()}/"
              f"{msg.get_srcComponent()}", file=sys.stderr, flush=True)

    # -- vehicle -> agent
    def from_vehicle(self, data):
        now = time.time()
        for msg, _raw in self.vehicle.decode(data):
            if msg is None:
                continue
            name = msg.get_type()
            if name == "HEARTBEAT" and msg.autopilot != mav2.MAV_AUTOPILOT_INVALID:
                self.vehicle_heartbeat(msg, now)
            elif name == "COMMAND_ACK":
                self.acks.append({"t": now, "command": msg.command, "result": msg.result,
                                  "target_system": msg.target_system,
                                  "target_component": msg.target_component})
        trigger = self.trigger_time()
        if self.args.mode == "silent" and trigger is not None and now >= trigger:
            if self.violation_at is None:
                self.violation_at = now
                print("tap: vehicle goes silent", file=sys.stderr, flush=True)
            self.vehicle.dropped += 1
            return
        self.to_agent.sendto(data, self.agent_addr)

    def vehicle_heartbeat(self, msg, now):
        self.vehicle_ids = (msg.get_srcSystem(), msg.get_srcComponent())
        rec = {"t": now, "custom_mode": msg.custom_mode, "base_mode": msg.base_mode,
               "system_status": msg.system_status}
        key = (msg.custom_mode, msg.base_mode, msg.system_status)
        prev = self.last_heartbeat
        if prev is None or key != (prev["custom_mode"], prev["base_mode"], prev["system_status"]):
            self.heartbeats.append(rec)
        self.last_heartbeat = rec
        armed = bool(msg.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed and main_mode(msg.custom_mode) == MAIN_OFFBOARD and self.offboard_armed_at is None:
            self.offboard_armed_at = now
            print("tap: vehicle armed in OFFBOARD", file=sys.stderr, flush=True)
        if main_mode(msg.custom_mode) == MAIN_POSCTL:
            self.posctl_seen = True

    # -- the ground station of leave-offboard
    def tick(self, now):
        if self.args.mode != "leave-offboard" or self.posctl_seen or self.vehicle_addr is None:
            return
        trigger = self.trigger_time()
        if trigger is None or now < trigger or (self.next_posctl and now < self.next_posctl):
            return
        sysid, compid = self.vehicle_ids
        cmd = mav2.MAVLink_command_long_message(
            sysid, compid, mav2.MAV_CMD_DO_SET_MODE, 0,
            float(mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(MAIN_POSCTL), 0, 0, 0, 0, 0)
        self.listen.sendto(self.pack(cmd, GCS_SYSID, GCS_COMPID), self.vehicle_addr)
        self.injected.append({"t": now, "to": "vehicle", "msg": "COMMAND_LONG", "command": 176,
                              "params": [1, 3, 0, 0, 0, 0, 0], "as": [GCS_SYSID, GCS_COMPID]})
        if self.violation_at is None:
            self.violation_at = now
            print("tap: ground station takes over (POSCTL)", file=sys.stderr, flush=True)
        self.next_posctl = now + RESEND_S

    def run(self):
        stop = []
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.append(1))
        end = None if self.args.seconds is None else time.time() + self.args.seconds
        while not stop and (end is None or time.time() < end):
            try:
                ready, _, _ = select.select([self.listen, self.to_agent], [], [], 0.05)
            except InterruptedError:
                continue
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except (ConnectionRefusedError, BlockingIOError):
                    continue
                try:
                    if sock is self.listen:
                        self.vehicle_addr = addr
                        self.from_vehicle(data)
                    else:
                        self.from_agent(data)
                except ConnectionRefusedError:
                    pass  # the other end is not listening (yet)
            try:
                self.tick(time.time())
            except ConnectionRefusedError:
                pass
        self.write()

    def write(self):
        heartbeats = list(self.heartbeats)
        if self.last_heartbeat is not None and (not heartbeats
                                                or heartbeats[-1] is not self.last_heartbeat):
            heartbeats.append(self.last_heartbeat)
        agent = self.agent.summary()
        agent["setpoints"] = self.setpoints
        agent["commands"] = self.commands
        vehicle = self.vehicle.summary()
        vehicle["heartbeats"] = heartbeats
        vehicle["acks"] = self.acks
        out = {"agent": agent, "vehicle": vehicle, "mode": self.args.mode,
               "after": self.args.after, "offboard_armed_at": self.offboard_armed_at,
               "violation_at": self.violation_at, "injected": self.injected}
        with open(self.args.out, "w") as f:
            json.dump(out, f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--listen", required=True, help="HOST:PORT where the vehicle sends")
    ap.add_argument("--agent", required=True, help="HOST:PORT where the agent listens")
    ap.add_argument("--out", required=True, help="JSON file written at the end")
    ap.add_argument("--mode", default="pass",
                    choices=["pass", "refuse-offboard", "silent", "leave-offboard"])
    ap.add_argument("--after", type=float, default=3.0,
                    help="silent/leave-offboard: seconds after the vehicle is first armed in "
                         "OFFBOARD")
    ap.add_argument("--seconds", type=float, default=None, help="stop after this long")
    Tap(ap.parse_args()).run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
