#!/usr/bin/env python3
"""Vectorized, centralized numpy peer of the runtime for fault-free adaptive missions.

What it simulates
-----------------
One process, one set of numpy arrays for the whole swarm, replaying what
`orchestrator simulate` computes for a mission without faults (written for
`scenarios/fire6-nofault.toml`):

* Plant (plant/world/src/lib.rs): each UAV and the target are 2-D double integrators,
  state rows [px, vx, py, vy] in an (N+1, 4) array (row N is the target). One
  classical RK4 step per plant tick dt, the command held constant over the step
  (zero-order hold), the disturbance kappa_i theta(t) and the target input
  kappa_0 theta_0(t) evaluated at the RK4 stage times t, t+dt/2, t+dt.
* Controller (agent/brain/src/controller.rs, riccati.rs, formation.rs, brain.rs): the
  adaptive protocol. P from the ARE (matrix-sign iteration, as are.rs does it),
  K = -R^-1 B^T P, Gamma = P B R^-1 B^T P, Xi = (P B)^T. Per control tick the
  coupling gains c (N,), the estimates of kappa_0 (N, 2, m0) and kappa_i (N, 2, m)
  are advanced first (semi-implicit Euler, as the Rust controller does) and the
  command is then formed from the updated estimates. Circular formation slot i
  for UAV i, offsets f_i(t) and feed-forward gamma_i(t).
* Information pattern (contract/src/lockstep/inbox.rs, orchestrator/src/sim.rs):
  UAV i only uses its radio neighbours' shared offsets x_j - f_j (adjacency
  matrix of the mission's single [[links]] interval) and, when pinned, the target
  state. With `hardware.delay_ticks = d` (default 1, which is what fire6-nofault
  uses) the share heard at control tick k is the one sent at k - d, moved forward
  by d periods of free motion (brain.rs `propagate`); nothing is heard before
  tick d. With d = 0 the shares of the same tick are used.
* Output as the analysis writes it (orchestrator/src/analysis.rs): the error of
  UAV i is |p_i - p_0 - f_i(t)| at the trajectory sample ticks (every
  `output.sample_period`, before that tick's step, plus the final state),
  computed from positions rounded to the 1e-6 m of trajectory.csv; the window
  maxima are over from <= t < until.

The basis functions, kappa matrices, initial states, gains, dt, control period
and sample period are read from the mission file; the state-independent time
functions (base functions at the RK4 stage times, formation offsets and
feed-forward) are tabulated in blocks of ticks, the rest is a Python loop over
ticks with no loop over UAVs.

What it leaves out (and refuses, exit 2)
----------------------------------------
Faults of any kind, [random_kills], the static and robust protocols, collision
avoidance and obstacles, sensor noise, bounded motors (max_accel), time-varying
radio schedules (more than one [[links]] interval) and partitioned intervals,
slot assignment at take-off, and missions in which some UAV would lose the
target information long enough to hold station. Not modelled because a
fault-free mission never exercises them: membership and heartbeats (no UAV is
ever declared lost), the Hungarian reassignment, the backup sensors (they pin
only after the UAV they cover has left), the autopilot failsafe, and the
actuator-health estimator (it only acts when it detects a loss of
effectiveness; the Rust logs of the runs below hold no health event). The
mission is assumed to pass the Rust validation (`orchestrator check`).

Validation (against `orchestrator simulate ... --no-plot`, release binary, same machine)
-------------------------------------------------------------------------------------
fire6-nofault (6 UAVs, 100,000 ticks, one period of radio latency):
  errors.csv: all 60,006 rows equal to the printed 1e-6 m (max |difference| 0);
  positions before rounding within 5e-7 m of trajectory.csv (its rounding step)
  and equal once rounded; final coupling gains within 3.1e-15 (relative) of
  the values in the agents' logs; P within 2 ulp of the logged P.
  max error over [45, 50) s: 0.2755667558624409 m here, 0.2755667558624409 m
  in the Rust summary (UAV 4); over [95, 100) s: 0.3951090957193991 m in both.
fire6-nofault-delay0 (no latency), moving3 (3 UAVs, 180 s, no wind) and two
20 s variants of fire6-nofault (control_period 2 ms; delay_ticks = 2) agree
the same way: errors.csv equal to every printed digit, window maxima equal.
wall_s covers the loop and the tables of time functions it builds; imports,
parsing and the controller design are left out. Three runs of fire6-nofault
took 3.64-3.88 s (Python 3.11.7, numpy 2.4.6, 2 cores with a build running
beside it; `orchestrator simulate` took 0.52-0.65 s between them). Building
the tables per tick instead of per block gives the same numbers in 7.2-8.0 s.

Usage
-----
    python scripts/peer_numpy.py SCENARIO.toml [--errors OUT.csv]

Needs numpy (scipy is not used). The mission is parsed with tomllib (Python
>= 3.11) or, on older interpreters, the tomli package if it is installed.

Prints one JSON object: n, ticks, wall_s, max_error_<from>_<until> for each
max_error_below (and max_error_above) expectation, with per-UAV maxima, the
final coupling gains, and the Python and numpy versions. --errors writes
t,uav,pos_err,err_x,err_y,slot,n rows, the layout of the Rust errors.csv.
"""

import argparse
import json
import math
import platform
import sys
import time

import numpy as np

try:
    import tomllib  # Python >= 3.11
except ModuleNotFoundError:  # pragma: no cover - older interpreters
    try:
        import tomli as tomllib  # same API, if installed
    except ModuleNotFoundError:
        tomllib = None


class Unsupported(Exception):
    """The mission asks for something this peer does not implement."""


# ----------------------------------------------------------------------------
# Mission file
# ----------------------------------------------------------------------------

TOP_LEVEL_KEYS = {
    "name", "description", "dt", "control_period", "duration", "formation", "gains",
    "target", "wind", "uav", "links", "backup_sensor", "faults", "random_kills",
    "fault_tolerance", "hardware", "avoidance", "obstacles", "expect", "output",
}


def parse_basis(text):
    """One base function t^p * trig(w t) as (p, trig, w), with the forms basis.rs accepts."""
    s = "".join(text.split())
    if s == "1":
        return (0, "one", 0.0)
    if s == "t":
        return (1, "one", 0.0)
    t_pow, rest = 0, s
    for prefix in ("t*", "t"):
        if s.startswith(prefix) and s[len(prefix):].startswith(("sin", "cos")):
            t_pow, rest = 1, s[len(prefix):]
            break
    if rest.startswith("sin("):
        trig = "sin"
    elif rest.startswith("cos("):
        trig = "cos"
    else:
        raise Unsupported(f"base function {text!r} is not one of 1, t, sin(w t), cos(w t), t sin(w t), t cos(w t)")
    inner = rest[4:]
    if not (inner.endswith(")") and inner[:-1].endswith("t")):
        raise Unsupported(f"base function {text!r}: the argument must read (w t)")
    inner = inner[:-2]
    if inner.endswith("*"):
        inner = inner[:-1]
    omega = 1.0 if inner == "" else float(inner)
    return (t_pow, trig, omega)


def eval_basis(basis, t):
    """Values of a list of base functions at the times t (any shape): shape t.shape + (m,)."""
    t = np.asarray(t, dtype=np.float64)
    out = np.empty(t.shape + (len(basis),))
    for j, (t_pow, trig, omega) in enumerate(basis):
        if trig == "sin":
            f = np.sin(omega * t)
        elif trig == "cos":
            f = np.cos(omega * t)
        else:
            f = np.ones_like(t)
        out[..., j] = t * f if t_pow == 1 else f
    return out


def kappa_rows(k, m, what):
    """A 2 x m kappa matrix; absent means zero."""
    if not k:
        return np.zeros((2, m))
    a = np.array(k, dtype=np.float64)
    if a.shape != (2, m):
        raise Unsupported(f"{what}: expected 2 rows of {m} columns, got shape {a.shape}")
    return a


def load_mission(path):
    """Reads the mission and returns the plain numbers the simulation needs; refuses what
    the peer does not implement."""
    if tomllib is None:
        raise Unsupported("no TOML parser: needs Python >= 3.11 (tomllib) or the tomli package")
    with open(path, "rb") as fh:
        s = tomllib.load(fh)

    problems = []
    unknown = sorted(set(s) - TOP_LEVEL_KEYS)
    if unknown:
        problems.append(f"unknown top-level keys {unknown}")
    if s.get("faults"):
        problems.append(f"[[faults]] ({len(s['faults'])} scheduled): fault handling is not implemented")
    if "random_kills" in s:
        problems.append("[random_kills]: fault handling is not implemented")
    gains = {"q": [1.0] * 4, "r": [1.0] * 2, "rho": 0.1, "tau": 1.0, "sigma": 1.0, "c0": 1.0,
             "protocol": "adaptive", **s.get("gains", {})}
    if gains["protocol"] != "adaptive":
        problems.append(f"protocol {gains['protocol']!r}: only the adaptive protocol is implemented")
    if "avoidance" in s or s.get("obstacles"):
        problems.append("[avoidance] / [[obstacles]]: collision avoidance is not implemented")
    hw = {"position_noise": 0.0, "velocity_noise": 0.0, "noise_seed": 0, "delay_ticks": 1, **s.get("hardware", {})}
    if hw["position_noise"] != 0.0 or hw["velocity_noise"] != 0.0:
        problems.append("hardware sensor noise is not implemented")
    if "max_accel" in hw:
        problems.append("hardware.max_accel (bounded motors, anti-windup) is not implemented")
    if len(s["links"]) != 1:
        problems.append(f"{len(s['links'])} [[links]] intervals: only a fixed radio graph is implemented")
    links = s["links"][0]
    if links.get("partitioned", False):
        problems.append("a partitioned [[links]] interval (station keeping) is not implemented")
    formation = s["formation"]
    if formation.get("assign_at_start", False):
        problems.append("formation.assign_at_start (Hungarian assignment at take-off) is not implemented")
    if problems:
        raise Unsupported("; ".join(problems))

    dt = float(s["dt"])
    duration = float(s["duration"])
    every = max(round(s["control_period"] / dt), 1) if "control_period" in s else 1
    n = len(s["uav"])
    for i, u in enumerate(s["uav"]):
        if u["id"] != i + 1:
            raise Unsupported(f"uav[{i}].id is {u['id']}, expected {i + 1}")

    wind_theta = [parse_basis(b) for b in s.get("wind", {}).get("theta", [])]
    target = s["target"]
    target_theta = [parse_basis(b) for b in target.get("theta", [])]
    m, m0 = len(wind_theta), len(target_theta)

    adjacency = np.zeros((n, n))
    for a, b in links["edges"]:
        adjacency[a - 1, b - 1] = adjacency[b - 1, a - 1] = 1.0
    pinned = np.zeros(n)
    for p in links["pinned"]:
        pinned[p - 1] = 1.0

    delay = int(hw["delay_ticks"])
    ft = {"silence_timeout": 0.05, **s.get("fault_tolerance", {})}
    control_dt = every * dt
    timeout_ticks = max(math.ceil(ft["silence_timeout"] / control_dt), 3)
    # A UAV that is not pinned holds station when its freshest target fix is older than four
    # silence timeouts. Fixes come from the UAV's own sensor (pinned or backup) or are relayed
    # one hop per max(delay, 1) control ticks; refuse graphs where that would happen.
    sensing = set(links["pinned"]) | {b["uav"] for b in s.get("backup_sensor", [])}
    hops = {u: 0 for u in sensing}
    frontier = sorted(sensing)
    while frontier:
        nxt = []
        for u in frontier:
            for v in np.flatnonzero(adjacency[u - 1]) + 1:
                if int(v) not in hops:
                    hops[int(v)] = hops[u] + 1
                    nxt.append(int(v))
        frontier = nxt
    for u in range(1, n + 1):
        if u not in hops or hops[u] * max(delay, 1) > 4 * timeout_ticks:
            raise Unsupported(f"UAV {u} would hold station for lack of target information")

    expect = []
    for e in s.get("expect", []):
        if e["kind"] in ("max_error_below", "max_error_above"):
            expect.append((e["kind"], float(e["from"]), float(e["until"]), float(e["limit"])))

    return {
        "name": s["name"],
        "n": n,
        "dt": dt,
        "every": every,
        "ticks": round(duration / dt),
        "sample_every": max(round(s.get("output", {}).get("sample_period", 0.01) / dt), 1),
        "radius": float(formation["radius"]),
        "omega": float(formation["omega"]),
        "gains": gains,
        "delay": delay,
        "x0": np.array(target["x0"], dtype=np.float64),
        "target_theta": target_theta,
        "target_kappa": kappa_rows(target.get("kappa", []), m0, "target.kappa"),
        "wind_theta": wind_theta,
        "uav_x0": np.array([[u["p0"][0], u.get("v0", [0.0, 0.0])[0], u["p0"][1], u.get("v0", [0.0, 0.0])[1]]
                            for u in s["uav"]], dtype=np.float64),
        "uav_kappa": np.array([kappa_rows(u.get("kappa", []), m, f"uav[{i}].kappa")
                               for i, u in enumerate(s["uav"])]).reshape(n, 2, m),
        "adjacency": adjacency,
        "pinned": pinned,
        "expect": expect,
    }


# ----------------------------------------------------------------------------
# Controller design (the ARE, solved the way agent/brain/src/riccati.rs solves it)
# ----------------------------------------------------------------------------

def solve_care(a, b, q, r):
    """Stabilizing solution of A^T P + P A + Q - P B R^-1 B^T P = 0 via the matrix sign
    function of the Hamiltonian (Newton iteration with determinant scaling)."""
    n = a.shape[0]
    s = b @ np.linalg.inv(r) @ b.T
    z = np.block([[a, -s], [-q, -a.T]])
    for _ in range(100):
        det = np.linalg.det(z)
        if not np.isfinite(det) or det == 0.0:
            raise ValueError("Hamiltonian is singular")
        scale = abs(det) ** (1.0 / (2 * n))
        nxt = (z / scale + np.linalg.inv(z) * scale) * 0.5
        change = np.linalg.norm(nxt - z) / max(np.linalg.norm(nxt), 1.0)
        z = nxt
        if change < 1e-13:
            break
    else:
        raise ValueError("sign iteration did not converge")
    eye = np.eye(n)
    lhs = np.vstack([z[:n, n:], z[n:, n:] + eye])
    rhs = -np.vstack([z[:n, :n] + eye, z[n:, :n]])
    p = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    p = (p + p.T) * 0.5
    res = np.linalg.norm(a.T @ p + p @ a + q - p @ s @ p)
    if not res / max(np.linalg.norm(q), 1.0) < 1e-8:
        raise ValueError(f"ARE residual {res:e} too large")
    return p


def protocol_gains(q_diag, r_diag):
    """P, K = -R^-1 B^T P, Gamma = P B R^-1 B^T P and Xi = (P B)^T of the double integrator."""
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    b = np.zeros((4, 2))
    b[1, 0] = b[3, 1] = 1.0
    q, r = np.diag(q_diag), np.diag(r_diag)
    p = solve_care(a, b, q, r)
    r_inv = np.linalg.inv(r)
    pb = p @ b
    return p, -(r_inv @ b.T @ p), pb @ r_inv @ pb.T, pb.T


# ----------------------------------------------------------------------------
# Simulation
# ----------------------------------------------------------------------------

BLOCK = 2000  # ticks per block of tabulated time functions


def simulate(ms):
    n, dt, every, ticks = ms["n"], ms["dt"], ms["every"], ms["ticks"]
    g = ms["gains"]
    cdt = every * dt  # control period
    _, K, Gamma, Xi = protocol_gains(g["q"], g["r"])
    KT, XiT = K.T.copy(), Xi.T.copy()
    dt_rho, dt_tau, dt_sigma = cdt * g["rho"], cdt * g["tau"], cdt * g["sigma"]

    radius, omega = ms["radius"], ms["omega"]
    phase = 2.0 * np.arange(n) * math.pi / n  # slot i+1 of n
    wr, mwr, mwwr = omega * radius, -omega * radius, -omega * omega * radius

    A = ms["adjacency"]
    gpin = ms["pinned"][:, None]
    diag = (A.sum(axis=1)[:, None] + gpin)  # degree plus pinning
    delay = ms["delay"]
    share_age = delay * cdt

    # Plant forcing: one kappa row pair per body over the wind and target base functions
    # together (row n is the target, which takes no command).
    wind, tgt = ms["wind_theta"], ms["target_theta"]
    m, m0 = len(wind), len(tgt)
    kall = np.zeros((n + 1, 2, m + m0))
    kall[:n, :, :m] = ms["uav_kappa"]
    kall[n, :, m:] = ms["target_kappa"]
    basis = wind + tgt

    # State.
    X = np.vstack([ms["uav_x0"], ms["x0"]])  # (n+1, 4): UAVs, then the target
    c = np.full(n, float(g["c0"]))
    kappa0_hat = np.zeros((n, 2, m0))
    kappa_hat = np.zeros((n, 2, m))
    U = np.zeros((n + 1, 2))  # held commands; the target row stays zero
    history = np.zeros((delay + 1, n, 4))  # shared offsets of the last delay+1 control ticks
    h, hh, h6 = dt, dt / 2.0, dt / 6.0
    k1, k2, k3, k4 = (np.empty((n + 1, 4)) for _ in range(4))

    se = ms["sample_every"]
    rows = list(range(0, ticks, se)) + ([ticks] if ticks % se == 0 else [])
    rec = np.empty((len(rows), n + 1, 2))
    ri = 0

    def deriv(x, acc, out):
        out[:, 0::2] = x[:, 1::2]
        out[:, 1::2] = acc
        return out

    start = time.perf_counter()
    for b0 in range(0, ticks, BLOCK):
        nb = min(BLOCK, ticks - b0)
        t = np.arange(b0, b0 + nb, dtype=np.float64) * dt
        # Base functions at the RK4 stage times of each tick and the forcing they give each
        # body: (nb, 3, n+1, 2). The controller's theta at a tick is stage 0.
        theta_st = eval_basis(basis, np.stack([t, t + h / 2.0, t + h], axis=1))  # (nb, 3, m+m0)
        forcing = np.einsum("bsj,naj->bsna", theta_st, kall)
        th_wind = theta_st[:, 0, :m]
        th_tgt = theta_st[:, 0, m:]
        # Formation offsets f_i(t) (nb, n, 4) and feed-forward gamma_i(t) (nb, n, 2).
        ang = omega * t[:, None] + phase[None, :]
        sn, cs = np.sin(ang), np.cos(ang)
        F = np.stack([radius * sn, wr * cs, radius * cs, mwr * sn], axis=2)
        gamma = np.stack([mwwr * sn, mwwr * cs], axis=2)

        for b in range(nb):
            k = b0 + b
            if k % se == 0:
                rec[ri] = X[:, 0::2]
                ri += 1
            if k % every == 0:
                kc = k // every
                own = X[:n] - F[b]  # x_i - f_i
                if delay == 0:
                    heard = own
                else:
                    history[kc % (delay + 1)] = own
                    sent = history[(kc - delay) % (delay + 1)]
                    heard = sent.copy()
                    heard[:, 0::2] += sent[:, 1::2] * share_age  # free motion to now
                if kc >= delay:
                    xi = diag * own - A @ heard - gpin * X[n]
                else:  # nothing heard yet: only the pinned UAVs' target term
                    xi = gpin * (own - X[n])
                # Adaptive laws first, then the command from the updated estimates.
                c += dt_rho * np.einsum("ij,ij->i", xi @ Gamma, xi)
                e = xi @ XiT  # (n, 2)
                kappa0_hat -= e[:, :, None] * (dt_tau * th_tgt[b])
                kappa_hat += e[:, :, None] * (dt_sigma * th_wind[b])
                U[:n] = ((xi @ KT) * c[:, None] + gamma[b]
                         + (kappa0_hat * th_tgt[b]).sum(axis=2)
                         - (kappa_hat * th_wind[b]).sum(axis=2))
            # One RK4 step of every body under the held commands.
            acc = U + forcing[b]  # (3, n+1, 2): accelerations at t, t+h/2, t+h
            deriv(X, acc[0], k1)
            deriv(X + k1 * hh, acc[1], k2)
            deriv(X + k2 * hh, acc[1], k3)
            deriv(X + k3 * h, acc[2], k4)
            X += h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    if ticks % se == 0:
        rec[ri] = X[:, 0::2]
    wall = time.perf_counter() - start

    return {"wall_s": wall, "rows": np.array(rows), "positions": rec, "c": c}


def formation_errors(ms, result):
    """Per-sample errors as the analysis computes them from trajectory.csv: positions at its
    1e-6 m resolution, time at its 1e-3 s resolution."""
    n = ms["n"]
    t = np.round(result["rows"] * ms["dt"], 3)
    p = np.round(result["positions"], 6)  # (rows, n+1, 2)
    ang = ms["omega"] * t[:, None] + 2.0 * np.arange(n)[None, :] * math.pi / n
    qx = p[:, n, 0:1] + ms["radius"] * np.sin(ang)
    qy = p[:, n, 1:2] + ms["radius"] * np.cos(ang)
    ex, ey = p[:, :n, 0] - qx, p[:, :n, 1] - qy
    return t, ex, ey, np.sqrt(ex * ex + ey * ey)


def window_key(a, b):
    fmt = lambda x: (f"{x:g}").replace(".", "p").replace("-", "m")
    return f"max_error_{fmt(a)}_{fmt(b)}"


def main(argv=None):
    ap = argparse.ArgumentParser(description="Vectorized numpy peer of a fault-free adaptive mission.")
    ap.add_argument("scenario", help="mission TOML file")
    ap.add_argument("--errors", metavar="OUT.csv", help="write per-sample formation errors (errors.csv layout)")
    args = ap.parse_args(argv)
    try:
        ms = load_mission(args.scenario)
    except Unsupported as e:
        print(f"peer_numpy: {args.scenario}: not supported: {e}", file=sys.stderr)
        return 2
    except (OSError, KeyError, ValueError, TypeError) as e:
        print(f"peer_numpy: {args.scenario}: cannot read the mission: {e!r}", file=sys.stderr)
        return 2

    result = simulate(ms)
    t, ex, ey, err = formation_errors(ms, result)
    out = {"scenario": ms["name"], "n": ms["n"], "ticks": ms["ticks"], "wall_s": round(result["wall_s"], 4)}
    for kind, a, b, limit in ms["expect"]:
        inside = (t >= a) & (t < b)
        per_uav = err[inside].max(axis=0) if inside.any() else np.zeros(ms["n"])
        key = window_key(a, b)
        out[key] = float(per_uav.max())
        out[key + "_per_uav"] = [float(x) for x in per_uav]
        out[key + "_pass"] = bool(per_uav.max() < limit) if kind == "max_error_below" else bool(per_uav.max() > limit)
    out["final_c"] = [float(x) for x in result["c"]]
    out["python"] = platform.python_version()
    out["numpy"] = np.__version__

    if args.errors:
        e6, x6, y6 = (np.round(a, 6).tolist() for a in (err, ex, ey))
        with open(args.errors, "w") as fh:
            fh.write("t,uav,pos_err,err_x,err_y,slot,n\n")
            for r, tr in enumerate(t.tolist()):
                for i in range(ms["n"]):
                    fh.write(f"{tr!r},{i + 1},{e6[r][i]!r},{x6[r][i]!r},{y6[r][i]!r},{i + 1},{ms['n']}\n")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
