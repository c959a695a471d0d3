#!/usr/bin/env python3
"""MAVSDK 4.x (the native binding, `import mavsdk`, not the gRPC wrapper) as a ground station
against one PX4-like vehicle: discover it, read telemetry, walk the offboard start rules,
arm, fly a velocity and an acceleration setpoint, stop offboard, and write every observation
and result to --out (JSON).

Usage: mavsdk_client.py --port P [--host 127.0.0.1] --out FILE.json

Steps and what they find out:
 1. first_autopilot(timeout): discovery (system id, autopilot and vehicle type).
 2. telemetry: position+velocity NED, armed, flight mode.
 3. Offboard.start() before any setpoint was set: MAVSDK's own refusal (NO_SETPOINT_SET).
 4. set_velocity_ned() then start() at once: does the vehicle refuse because the stream has
    not run 1 s? (Put mavlink_tap.py in between to see whether MAVSDK streams setpoints
    before start() is called, and at what rate.)
 5. start() again after the setpoint has been set for more than 1 s: expected to succeed.
 6. arm (PX4 allows OFFBOARD first, then arming).
 7. velocity NED for --fly-s, then acceleration NED for --fly-s: positions before and after
    each; the motion must be along the commanded NED direction.
 8. stop(): back to hold; disarm.
"""

import argparse
import json
import math
import sys
import threading
import time

import mavsdk
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action, ActionError
from mavsdk.plugins.offboard import (AccelerationNed, Offboard, OffboardError,
                                     VelocityNedYaw)
from mavsdk.plugins.telemetry import Telemetry


class Recorder:
    def __init__(self):
        self.t0 = time.time()
        self.lock = threading.Lock()
        self.out = {"mavsdk_python": mavsdk.__version__, "steps": [], "flight_modes": [],
                    "armed": [], "log": [], "ok": False}

    def step(self, name, **fields):
        entry = {"step": name, "t": time.time(), "since_start": round(time.time() - self.t0, 3)}
        entry.update(fields)
        with self.lock:
            self.out["steps"].append(entry)
        print(f"mavsdk_client {entry['since_start']:7.3f}s {name}: "
              + ", ".join(f"{k}={v}" for k, v in fields.items()), file=sys.stderr, flush=True)
        return entry


def attempt(rec, name, fn, *args):
    """Run one MAVSDK call; record its result or the exception it raised."""
    t = time.time()
    try:
        result = fn(*args)
        return rec.step(name, ok=True, result=getattr(result, "name", str(result)),
                        took_s=round(time.time() - t, 3))
    except (OffboardError, ActionError) as e:
        return rec.step(name, ok=False, result=e.result.name, error=str(e),
                        took_s=round(time.time() - t, 3))


def position(telemetry):
    pv = telemetry.position_velocity_ned()
    p, v = pv.position, pv.velocity
    return {"north_m": p.north_m, "east_m": p.east_m, "down_m": p.down_m,
            "vn": v.north_m_s, "ve": v.east_m_s, "vd": v.down_m_s}


def wait_for(pred, timeout, period=0.05):
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(period)
    return pred()


def moved_along(before, after, want_n, want_e):
    """True when the displacement points within 30 degrees of the commanded direction."""
    dn, de = after["north_m"] - before["north_m"], after["east_m"] - before["east_m"]
    dist = math.hypot(dn, de)
    norm = math.hypot(want_n, want_e)
    if dist < 0.5 or norm == 0:
        return False, dn, de
    cos = (dn * want_n + de * want_e) / (dist * norm)
    return cos > math.cos(math.radians(30)), dn, de


def run(args, rec):
    def on_log(level, message, file, line):
        with rec.lock:
            if len(rec.out["log"]) < 400:
                rec.out["log"].append({"t": round(time.time() - rec.t0, 3), "level": level.name,
                                       "msg": message})
        return not args.verbose  # True: keep MAVSDK's own printing quiet

    mavsdk.log_subscribe(on_log)
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    sdk = Mavsdk(config)
    rec.out["mavsdk_version"] = sdk.version()
    url = f"udpin://{args.host}:{args.port}"
    rec.step("add_any_connection", url=url, result=sdk.add_any_connection(url).name)

    system = sdk.first_autopilot(args.discover_s)
    if system is None:
        rec.step("first_autopilot", ok=False, timeout_s=args.discover_s)
        return
    rec.step("first_autopilot", ok=True, system_id=system.get_system_id(),
             component_ids=system.component_ids(), autopilot=system.autopilot_type().name,
             vehicle=system.vehicle_type().name, connected=system.is_connected())

    telemetry = Telemetry(system)
    offboard = Offboard(system)
    action = Action(system)

    def on_mode(mode, _ud):
        with rec.lock:
            rec.out["flight_modes"].append({"t": round(time.time() - rec.t0, 3),
                                            "mode": mode.name})

    def on_armed(armed, _ud):
        with rec.lock:
            rec.out["armed"].append({"t": round(time.time() - rec.t0, 3), "armed": bool(armed)})

    telemetry.subscribe_flight_mode(on_mode)
    telemetry.subscribe_armed(on_armed)

    got = wait_for(lambda: not math.isnan(position(telemetry)["north_m"]), 5.0)
    rec.step("telemetry", position_seen=got, position=position(telemetry),
             armed=telemetry.armed(), flight_mode=telemetry.flight_mode().name)

    # 3. start with no setpoint: MAVSDK itself should refuse.
    attempt(rec, "offboard_start_before_setpoint", offboard.start)
    rec.step("offboard_is_active", active=offboard.is_active())

    # 4. a setpoint, then start at once.
    rec.step("set_velocity_ned_zero",
             result=offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0)).name)
    attempt(rec, "offboard_start_at_once", offboard.start)
    rec.step("offboard_is_active", active=offboard.is_active(),
             flight_mode=telemetry.flight_mode().name)

    # 5. start after the setpoint has been set (and, if MAVSDK streams it, streamed) > 1 s.
    time.sleep(args.stream_wait_s)
    rec.step("set_velocity_ned_zero",
             result=offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0)).name)
    started = attempt(rec, "offboard_start_after_stream", offboard.start)
    wait_for(lambda: telemetry.flight_mode().name == "OFFBOARD", 2.5)
    rec.step("offboard_is_active", active=offboard.is_active(),
             flight_mode=telemetry.flight_mode().name)

    # 6. arm while in OFFBOARD (PX4's order); if that fails, the step records why.
    if not telemetry.armed():
        attempt(rec, "arm", action.arm)
    wait_for(telemetry.armed, 2.5)
    rec.step("armed", armed=telemetry.armed(), flight_mode=telemetry.flight_mode().name)
    if not started["ok"]:
        # The other order: arm first (in hold), then start offboard.
        attempt(rec, "offboard_start_after_arm", offboard.start)
        wait_for(lambda: telemetry.flight_mode().name == "OFFBOARD", 2.5)

    def fly(kind, n, e, unit, send):
        """Sends one setpoint, flies it for --fly-s and records whether it moved along it."""
        before = position(telemetry)
        rec.step(f"set_{kind}_ned", result=send().name,
                 **{f"north_{unit}": n, f"east_{unit}": e}, position=before)
        time.sleep(args.fly_s)
        after = position(telemetry)
        ok, dn, de = moved_along(before, after, n, e)
        rec.step(f"{kind}_result", position=after, moved_north=dn, moved_east=de,
                 along_command=ok, flight_mode=telemetry.flight_mode().name)
        return ok

    # 7a. velocity NED; 7b. acceleration NED, from rest.
    vn, ve = args.vel_n, args.vel_e
    checks = [fly("velocity", vn, ve, "m_s",
                  lambda: offboard.set_velocity_ned(VelocityNedYaw(vn, ve, 0.0, 0.0)))]
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    time.sleep(0.5)
    an, ae = args.acc_n, args.acc_e
    checks.append(fly("acceleration", an, ae, "m_s2",
                      lambda: offboard.set_acceleration_ned(AccelerationNed(an, ae, 0.0))))
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    time.sleep(0.5)

    # 8. stop offboard (MAVSDK switches to hold), then disarm.
    attempt(rec, "offboard_stop", offboard.stop)
    wait_for(lambda: telemetry.flight_mode().name != "OFFBOARD", 2.5)
    rec.step("after_stop", active=offboard.is_active(),
             flight_mode=telemetry.flight_mode().name, position=position(telemetry))
    time.sleep(args.linger_s)  # lets a tap in between see whether setpoints keep coming
    attempt(rec, "disarm", action.disarm)
    wait_for(lambda: not telemetry.armed(), 2.5)
    rec.step("end", armed=telemetry.armed(), flight_mode=telemetry.flight_mode().name)
    rec.out["ok"] = all(checks)
    rec.out["moved_along_commands"] = checks


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port", type=int, required=True, help="UDP port to listen on (udpin)")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (or 0.0.0.0)")
    ap.add_argument("--out", required=True, help="JSON file of every observation")
    ap.add_argument("--discover-s", type=float, default=10.0)
    ap.add_argument("--stream-wait-s", type=float, default=1.5)
    ap.add_argument("--fly-s", type=float, default=3.0)
    ap.add_argument("--linger-s", type=float, default=1.0)
    ap.add_argument("--vel-n", type=float, default=1.0)
    ap.add_argument("--vel-e", type=float, default=-0.5)
    ap.add_argument("--acc-n", type=float, default=-0.4)
    ap.add_argument("--acc-e", type=float, default=0.6)
    ap.add_argument("--verbose", action="store_true", help="let MAVSDK print its own log")
    args = ap.parse_args()
    rec = Recorder()
    try:
        run(args, rec)
    finally:
        with open(args.out, "w") as f:
            json.dump(rec.out, f, indent=1)
    return 0 if rec.out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
