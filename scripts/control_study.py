#!/usr/bin/env python3
"""Control-rate study: fire6 (UAV 6 killed at 50 s) flown in-process at several control
periods with the paper's law and the robust variant, with one period of radio latency and
with none (neighbours' states of the same instant, `delay_ticks = 0`); prints a Markdown table
of the maximum tracking error per window, and the paper's three experiments at 2 Hz.

Usage: scripts/control_study.py [--bin target/release/orchestrator] [--out DIR]
Every number comes from a real `orchestrator simulate` run (its errors.csv); nothing is
computed here but the maxima. The plant step stays 1 ms (10 ms for the 2 Hz experiments).
"""
import argparse
import csv
import math
import os
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def variant(name, dt, period, law, delay):
    text = open(os.path.join(ROOT, "scenarios", name + ".toml")).read()
    text = re.sub(r"^dt = .*$", f"dt = {dt}\ncontrol_period = {period}", text, count=1, flags=re.M)
    text = text.replace('protocol = "adaptive"', f'protocol = "{law}"')
    if delay != 1:
        text = text.replace("[[uav]]", f"[hardware]\ndelay_ticks = {delay}\n\n[[uav]]", 1)
    return text


def window_max(run, lo, hi):
    worst = 0.0
    with open(os.path.join(run, "errors.csv")) as f:
        for row in csv.DictReader(f):
            t = float(row["t"])
            if lo <= t < hi:
                e = float(row["pos_err"])
                worst = max(worst, e if math.isfinite(e) else math.inf)
    return worst


def fly(binary, out, name, dt, period, law, delay=1):
    tag = f"{name}-{law}-{period}-d{delay}"
    path = os.path.join(out, tag + ".toml")
    with open(path, "w") as f:
        f.write(variant(name, dt, period, law, delay))
    run = os.path.join(out, tag)
    p = subprocess.run([binary, "simulate", path, "--out", run, "--no-plot"], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{tag}: simulate failed:\n{p.stderr}")
    return run


def fmt(x):
    if not math.isfinite(x) or x > 1e3:
        return "diverges"
    return f"{x:.3f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "orchestrator"))
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    out = a.out or tempfile.mkdtemp(prefix="control-study-")
    os.makedirs(out, exist_ok=True)
    print("| control period | law | radio delay (periods) | max error [45, 50) s | max error [95, 100) s |")
    print("| --- | --- | --- | --- | --- |")
    for period in ["0.001", "0.005", "0.01", "0.02", "0.05"]:
        for law in ["adaptive", "robust"]:
            for delay in [0, 1]:
                run = fly(a.bin, out, "fire6", "0.001", period, law, delay)
                label = "paper" if law == "adaptive" else "robust"
                print(f"| {float(period) * 1000:g} ms | {label} | {delay} | {fmt(window_max(run, 45, 50))} "
                      f"| {fmt(window_max(run, 95, 100))} |")
    print()
    print("| mission at 2 Hz (plant step 10 ms) | law | judged windows (max error) |")
    print("| --- | --- | --- |")
    windows = {"switch3": [(90, 100), (140, 150), (190, 200), (240, 250)], "moving3": [(150, 180)], "loss3": [(110, 120)]}
    for name, ws in windows.items():
        for law in ["adaptive", "robust"]:
            run = fly(a.bin, out, name, "0.01", "0.5", law)
            label = "paper" if law == "adaptive" else "robust"
            cells = ", ".join(f"[{lo}, {hi}): {fmt(window_max(run, lo, hi))}" for lo, hi in ws)
            print(f"| {name} | {label} | {cells} |")
    print(f"\nrun directories in {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
