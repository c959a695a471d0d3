#!/usr/bin/env python3
"""A small PX4-like vehicle over MAVLink 2 (UDP), written with pymavlink.

It is an independent reference for the offboard rules the plant's simulated vehicles follow,
not a copy of them, and a partner for mavlink_tap.py and mavsdk_client.py:

- system id K (--uav), component id 1; sends from its own bound UDP socket to --peer and takes
  whatever arrives on that socket (replies go back to the same peer).
- HEARTBEAT at 1 Hz (quadrotor, PX4 autopilot, PX4 custom_mode encoding), LOCAL_POSITION_NED at
  --rate Hz. The world is a plane: z = -altitude, vz = 0; only a LAND descends.
- starts disarmed in AUTO_LOITER (hold), still, at --start N,E.
- SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED) for this system moves a point mass: with an
  acceleration block in use, v += a*dt; with a velocity block in use, v = v_sp. Other setpoints
  only keep the offboard signal alive.
- COMMAND_LONG / COMMAND_INT: DO_SET_MODE (176) and COMPONENT_ARM_DISARM (400) are answered with
  COMMAND_ACK; anything else with UNSUPPORTED. OFFBOARD is DENIED unless setpoints have arrived
  with no gap over 0.5 s (faster than 2 Hz) for at least --stream-s (1 s).
- offboard loss: no setpoint for --of-loss-t while in OFFBOARD -> AUTO_LOITER; still none after a
  further --fail-act-t -> the --loss-action (land: AUTO_LAND, descend, disarm on the ground).

Usage: fake_px4.py --uav K --peer 127.0.0.1:PORT [--seconds S] [--log FILE.json]
"""

import argparse
import json
import os
import signal
import socket
import select
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav2  # noqa: E402

# PX4 main modes and AUTO sub modes (px4_custom_mode.h).
MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD = 3, 4, 6
SUB_LOITER, SUB_RTL, SUB_LAND = 3, 5, 6
MODES = {
    (MAIN_POSCTL, 0): "POSCTL",
    (MAIN_AUTO, SUB_LOITER): "AUTO_LOITER",
    (MAIN_AUTO, SUB_RTL): "AUTO_RTL",
    (MAIN_AUTO, SUB_LAND): "AUTO_LAND",
    (MAIN_OFFBOARD, 0): "OFFBOARD",
}

IGNORE_POS = 0x007
IGNORE_VEL = 0x038
IGNORE_ACC = 0x1C0
STREAM_GAP_S = 0.5  # a setpoint at least every 0.5 s is "faster than 2 Hz"
HOLD_DECEL = 3.0  # m/s^2 with which hold / position mode brakes
LAND_SPEED = 0.7  # m/s


def custom_mode(main, sub):
    return (main << 16) | (sub << 24)


def hostport(text):
    host, _, port = text.rpartition(":")
    return (host or "127.0.0.1", int(port))


class Vehicle:
    def __init__(self, args):
        self.args = args
        self.sysid = args.uav
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(hostport(args.bind))
        self.peer = hostport(args.peer)
        self.mav = mav2.MAVLink(self, srcSystem=self.sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.t0 = time.monotonic()
        self.main, self.sub = MAIN_AUTO, SUB_LOITER
        self.armed = False
        north, east = (float(v) for v in args.start.split(","))
        self.n, self.e, self.alt = north, east, args.alt
        self.vn = self.ve = 0.0
        self.acc = None  # (an, ae) while an acceleration setpoint is in force
        self.vel = None  # (vn, ve) while a velocity setpoint is in force
        self.last_sp = None  # monotonic time of the last accepted setpoint
        self.stream_since = None  # start of the current gap-free run of setpoints
        self.loss_at = None  # when the offboard-loss hold began
        # What the log file gets.
        self.log = {
            "sysid": self.sysid,
            "modes": [],
            "commands": [],
            "by_msg": {},
            "bad": 0,
            "senders": {},
            "setpoints": {"count": 0, "first_t": None, "last_t": None, "type_masks": {},
                          "frames": {}, "ignored": 0},
        }
        self.note_mode("start")

    # -- pymavlink's file interface: MAVLink.send() writes here.
    def write(self, buf):
        self.sock.sendto(buf, self.peer)

    def now(self):
        return time.monotonic() - self.t0

    def mode_name(self):
        return MODES.get((self.main, self.sub), f"main{self.main}/sub{self.sub}")

    def note_mode(self, why):
        entry = {"t": time.time(), "since_start": round(self.now(), 3), "mode": self.mode_name(),
                 "armed": self.armed, "why": why}
        self.log["modes"].append(entry)
        print(f"fake_px4[{self.sysid}] {entry['since_start']:8.3f}s {entry['mode']} "
              f"armed={self.armed} ({why})", file=sys.stderr, flush=True)

    def set_mode(self, main, sub, why):
        if (main, sub) != (self.main, self.sub):
            self.main, self.sub = main, sub
            self.note_mode(why)
        if main != MAIN_OFFBOARD:
            self.acc = self.vel = None
        self.loss_at = None

    def stream_ok(self, now):
        return (self.last_sp is not None and now - self.last_sp <= STREAM_GAP_S
                and now - self.stream_since >= self.args.stream_s)

    # -- outgoing
    def heartbeat(self):
        base = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mav2.MAV_MODE_FLAG_SAFETY_ARMED
        status = mav2.MAV_STATE_ACTIVE if self.armed else mav2.MAV_STATE_STANDBY
        self.mav.send(self.mav.heartbeat_encode(
            mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_PX4, base,
            custom_mode(self.main, self.sub), status))

    def local_position(self):
        ms = int(self.now() * 1000) & 0xFFFFFFFF
        self.mav.send(self.mav.local_position_ned_encode(
            ms, self.n, self.e, -self.alt, self.vn, self.ve, 0.0))

    # -- incoming
    def receive(self, data):
        for msg in self.mav.parse_buffer(data) or []:
            name = msg.get_type()
            if name == "BAD_DATA":
                self.log["bad"] += 1
                continue
            self.log["by_msg"][name] = self.log["by_msg"].get(name, 0) + 1
            if name == "HEARTBEAT":
                key = f"{msg.get_srcSystem()}/{msg.get_srcComponent()}"
                self.log["senders"][key] = {"type": msg.type, "autopilot": msg.autopilot}
            elif name == "SET_POSITION_TARGET_LOCAL_NED":
                self.setpoint(msg)
            elif name in ("COMMAND_LONG", "COMMAND_INT"):
                self.command(msg, name)

    def setpoint(self, msg):
        if msg.target_system not in (0, self.sysid):
            return
        sp = self.log["setpoints"]
        if msg.coordinate_frame != mav2.MAV_FRAME_LOCAL_NED:
            sp["ignored"] += 1
            sp["frames"][str(msg.coordinate_frame)] = sp["frames"].get(str(msg.coordinate_frame), 0) + 1
            return
        now = self.now()
        if self.last_sp is None or now - self.last_sp > STREAM_GAP_S:
            self.stream_since = now
        self.last_sp = now
        sp["count"] += 1
        sp["first_t"] = sp["first_t"] or time.time()
        sp["last_t"] = time.time()
        mask = f"0x{msg.type_mask:04X}"
        sp["type_masks"][mask] = sp["type_masks"].get(mask, 0) + 1
        sp["frames"]["1"] = sp["frames"].get("1", 0) + 1
        if self.main != MAIN_OFFBOARD:
            return
        if not msg.type_mask & IGNORE_ACC:
            self.acc, self.vel = (msg.afx, msg.afy), None
        elif not msg.type_mask & IGNORE_VEL:
            self.vel, self.acc = (msg.vx, msg.vy), None
        else:
            self.acc = self.vel = None

    def command(self, msg, kind):
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (0, 1):
            return
        now = self.now()
        cmd = msg.command
        params = [msg.param1, msg.param2, msg.param3, msg.param4]
        if kind == "COMMAND_LONG":
            params += [msg.param5, msg.param6, msg.param7]
        else:
            params += [msg.x, msg.y, msg.z]
        result = mav2.MAV_RESULT_UNSUPPORTED
        why = ""
        if cmd == mav2.MAV_CMD_DO_SET_MODE:
            main, sub = int(params[1]), int(params[2])
            if not int(params[0]) & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result, why = mav2.MAV_RESULT_DENIED, "no custom mode flag"
            elif main == MAIN_OFFBOARD:
                if self.stream_ok(now):
                    result = mav2.MAV_RESULT_ACCEPTED
                    self.set_mode(MAIN_OFFBOARD, 0, "DO_SET_MODE")
                else:
                    result, why = mav2.MAV_RESULT_DENIED, "no setpoint stream"
            elif (main, sub) in MODES or main == MAIN_POSCTL:
                result = mav2.MAV_RESULT_ACCEPTED
                self.set_mode(main, 0 if main == MAIN_POSCTL else sub, "DO_SET_MODE")
            else:
                result, why = mav2.MAV_RESULT_DENIED, "mode not served"
        elif cmd == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            result = mav2.MAV_RESULT_ACCEPTED
            want = params[0] >= 0.5
            if want != self.armed:
                self.armed = want
                if not want:
                    self.vn = self.ve = 0.0
                self.note_mode("armed" if want else "disarmed")
        self.mav.send(self.mav.command_ack_encode(
            cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        self.log["commands"].append({
            "t": time.time(), "since_start": round(now, 3), "kind": kind, "command": cmd,
            "params": params, "from": [msg.get_srcSystem(), msg.get_srcComponent()],
            "result": result, "why": why})
        print(f"fake_px4[{self.sysid}] {now:8.3f}s {kind} {cmd} {[round(p, 3) for p in params]}"
              f" from {msg.get_srcSystem()}/{msg.get_srcComponent()} -> result {result} {why}",
              file=sys.stderr, flush=True)

    # -- the plant
    def step(self, dt, now):
        if self.main == MAIN_OFFBOARD and self.last_sp is not None \
                and now - self.last_sp > self.args.of_loss_t:
            self.set_mode(MAIN_AUTO, SUB_LOITER, "offboard lost")
            self.loss_at = now
        if self.loss_at is not None and self.main == MAIN_AUTO and self.sub == SUB_LOITER \
                and now - self.loss_at > self.args.fail_act_t:
            self.loss_at = None
            if self.args.loss_action == "land":
                self.set_mode(MAIN_AUTO, SUB_LAND, "offboard lost: failsafe action")
            elif self.args.loss_action == "rtl":
                self.set_mode(MAIN_AUTO, SUB_RTL, "offboard lost: failsafe action")
        if not self.armed:
            self.vn = self.ve = 0.0
            return
        if self.main == MAIN_OFFBOARD and self.acc is not None:
            self.vn += self.acc[0] * dt
            self.ve += self.acc[1] * dt
        elif self.main == MAIN_OFFBOARD and self.vel is not None:
            self.vn, self.ve = self.vel
        elif self.main != MAIN_OFFBOARD:
            speed = (self.vn ** 2 + self.ve ** 2) ** 0.5
            if speed > 0:
                k = max(0.0, speed - HOLD_DECEL * dt) / speed
                self.vn *= k
                self.ve *= k
        self.n += self.vn * dt
        self.e += self.ve * dt
        if self.main == MAIN_AUTO and self.sub == SUB_LAND:
            self.alt = max(0.0, self.alt - LAND_SPEED * dt)
            if self.alt == 0.0:
                self.armed = False
                self.vn = self.ve = 0.0
                self.note_mode("landed")

    def run(self):
        stop = []
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.append(1))
        period = 1.0 / self.args.rate
        next_tick = next_hb = time.monotonic()
        last_step = self.now()
        end = None if self.args.seconds is None else time.monotonic() + self.args.seconds
        while not stop and (end is None or time.monotonic() < end):
            timeout = max(0.0, min(next_tick, next_hb) - time.monotonic())
            try:
                ready, _, _ = select.select([self.sock], [], [], timeout)
            except InterruptedError:
                continue
            if ready:
                try:
                    data, _ = self.sock.recvfrom(65535)
                    self.receive(data)
                except ConnectionRefusedError:
                    pass
            mono = time.monotonic()
            try:
                if mono >= next_tick:
                    now = self.now()
                    self.step(now - last_step, now)
                    last_step = now
                    self.local_position()
                    next_tick += period
                    if next_tick < mono:
                        next_tick = mono + period
                if mono >= next_hb:
                    self.heartbeat()
                    next_hb += 1.0
            except ConnectionRefusedError:
                pass  # nobody listening on the peer port yet
        self.log["end"] = {"mode": self.mode_name(), "armed": self.armed,
                           "north": self.n, "east": self.e, "alt": self.alt}
        if self.args.log:
            with open(self.args.log, "w") as f:
                json.dump(self.log, f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--uav", type=int, default=1, help="system id K (1-based)")
    ap.add_argument("--peer", required=True, help="HOST:PORT the vehicle sends to")
    ap.add_argument("--bind", default="127.0.0.1:0", help="HOST:PORT of the vehicle's socket")
    ap.add_argument("--rate", type=float, default=50.0, help="LOCAL_POSITION_NED rate, Hz")
    ap.add_argument("--start", default="0,0", help="start point N,E in metres (NED)")
    ap.add_argument("--alt", type=float, default=10.0, help="altitude, m (z = -alt)")
    ap.add_argument("--stream-s", type=float, default=1.0,
                    help="setpoint stream needed before OFFBOARD is accepted, s")
    ap.add_argument("--of-loss-t", type=float, default=1.0, help="COM_OF_LOSS_T, s")
    ap.add_argument("--fail-act-t", type=float, default=5.0, help="COM_FAIL_ACT_T, s")
    ap.add_argument("--loss-action", choices=["land", "hold", "rtl"], default="land",
                    help="COM_OBL_RC_ACT after the hold")
    ap.add_argument("--seconds", type=float, default=None, help="run this long, then exit")
    ap.add_argument("--log", default=None, help="write a JSON log of what happened here")
    Vehicle(ap.parse_args()).run()


if __name__ == "__main__":
    main()
