#!/usr/bin/env python3
"""Control-rate study: fire6 (UAV 6 killed at 50 s) flown in-process at several control
periods with the paper's law and the robust variant, with one period of radio latency and
with none (neighbours' states of the same instant, `delay_ticks = 0`); prints a Markdown table
of the maximum tracking error per window and the re-formation time after the kill, and the
paper's three experiments at 2 Hz.

Usage: scripts/control_study.py [--bin target/release/orchestrator] [--out DIR]
       scripts/control_study.py --reform FIGURE.png [--bin ...] [--out DIR]
--reform draws where the re-formation time goes (docs/CONTROL.md): after fire6's kill for the
paper's law at 1 ms and the robust protocol at 1 ms and 10 ms, and after loss3's at 500 ms
(fire6 at 500 ms diverges before its kill, with either law), one column each: the survivors'
largest error, the parts of their command (feedback, feed-forward, identified target input
less disturbance, and the command sent, from their telemetry lines: every run here sets
`[output] command_parts = true`) and their coupling gain.
The robust runs are flown twice, the second with `reform_pin = false` (dashed). It needs
matplotlib.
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


def variant(name, dt, period, law, delay, pin=True):
    text = open(os.path.join(ROOT, "scenarios", name + ".toml")).read()
    text = re.sub(r"^dt = .*$", f"dt = {dt}\ncontrol_period = {period}", text, count=1, flags=re.M)
    text = text.replace('protocol = "adaptive"', f'protocol = "{law}"' + ("" if pin else "\nreform_pin = false"))
    # Telemetry with the command in its parts (the figure's middle rows).
    text = text.replace("[[uav]]", "[output]\ncommand_parts = true\n\n[[uav]]", 1)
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


def fly(binary, out, name, dt, period, law, delay=1, pin=True):
    tag = f"{name}-{law}-{period}-d{delay}" + ("" if pin else "-nopin")
    path = os.path.join(out, tag + ".toml")
    with open(path, "w") as f:
        f.write(variant(name, dt, period, law, delay, pin))
    run = os.path.join(out, tag)
    p = subprocess.run([binary, "simulate", path, "--out", run, "--no-plot"], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{tag}: simulate failed:\n{p.stderr}")
    return run


def reformed(run):
    """summary.json's `reformed_after_s` of the kill (None: not re-formed)."""
    import json
    with open(os.path.join(run, "summary.json")) as f:
        changes = json.load(f)["membership_changes"]
    return changes[0].get("reformed_after_s") if changes else None


def reform_cell(run, late_error):
    """The study table's re-formation cell: "-" where the run diverges by its end, "not agreed"
    where the kill's view never settles (every change after it superseded or disagreed)."""
    import json
    if not math.isfinite(late_error) or late_error > 1e3:
        return "-"
    with open(os.path.join(run, "summary.json")) as f:
        changes = [c for c in json.load(f)["membership_changes"] if not c["superseded"]]
    if not changes or not all(c["agreed"] for c in changes):
        return "not agreed"
    return secs(changes[0].get("reformed_after_s"))


def secs(x):
    return "-" if x is None else f"{x:.2f}"


def survivors_error(run, kill, survivors):
    """(t - kill, max error over the survivors) per sample after the kill."""
    worst = {}
    with open(os.path.join(run, "errors.csv")) as f:
        for row in csv.DictReader(f):
            t = float(row["t"])
            if t >= kill - 1.0 and int(row["uav"]) in survivors:
                e = float(row["pos_err"])
                worst[t] = max(worst.get(t, 0.0), e if math.isfinite(e) else 1e3)
    return sorted((t - kill, min(e, 1e3)) for t, e in worst.items())


def telemetry(run, kill, survivors):
    """Per sample time after `kill - 1` (relative to the kill), the survivors' mean coupling
    gain and the mean magnitude of each part of their command, from their telemetry lines:
    {t: {"c": .., "feedback": .., "feed_forward": .., "identified": .., "u": ..}}."""
    import json
    keys = ("c", "feedback", "feed_forward", "identified", "u")
    per_t = {}
    for uav in survivors:
        with open(os.path.join(run, f"agent-{uav}.jsonl")) as f:
            for line in f:
                ev = json.loads(line)
                if ev.get("event") != "telemetry" or ev["t"] < kill - 1.0:
                    continue
                row = per_t.setdefault(round(ev["t"] - kill, 6), {k: [] for k in keys})
                row["c"].append(ev["c"])
                for k in keys[1:]:
                    v = ev.get(k) or [math.nan, math.nan]
                    row[k].append(math.hypot(*(math.nan if x is None else x for x in v)))
    return {t: {k: sum(v) / len(v) for k, v in row.items()} for t, row in sorted(per_t.items())
            if len(row["c"]) == len(survivors)}


def reform_figure(a, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fire6 = ("fire6", "0.001", 50.0, [1, 2, 3, 4, 5])
    cases = [("fire6, paper, 1 ms", fire6, "0.001", "adaptive"), ("fire6, robust, 1 ms", fire6, "0.001", "robust"),
             ("fire6, robust, 10 ms", fire6, "0.01", "robust"),
             ("loss3, robust, 500 ms", ("loss3", "0.01", 60.0, [1, 2]), "0.5", "robust")]
    fig, axes = plt.subplots(4, len(cases), figsize=(16, 11), sharex=True, sharey="row")
    # (key, legend, colour, line width): the identified input under the command sent, which it
    # nearly equals where the disturbance dominates.
    parts = [("identified", "identified input", "C2", 2.5), ("feedback", "feedback c K xi", "C0", 1.0),
             ("feed_forward", "feed-forward gamma", "C1", 1.0), ("u", "command sent", "k", 0.7)]
    print("| law, control period | re-formed after the kill (s) | with `reform_pin = false` (s) |")
    print("| --- | --- | --- |")
    for col, (label, (name, dt, kill, survivors), period, law) in enumerate(cases):
        ax_e, ax_c = axes[0][col], axes[3][col]
        runs = [(fly(a.bin, out, name, dt, period, law), "-", "", axes[1][col])]
        if law == "robust":
            runs.append((fly(a.bin, out, name, dt, period, law, pin=False), "--", ", no pin", axes[2][col]))
        else:
            axes[2][col].text(0.5, 0.5, "the paper's law has no pin", ha="center", va="center",
                              transform=axes[2][col].transAxes, color="grey")
        for run, style, suffix, ax_u in runs:
            e = survivors_error(run, kill, survivors)
            ax_e.semilogy([x for x, _ in e], [y for _, y in e], style, color="C3", label="max error" + suffix)
            tel = telemetry(run, kill, survivors)
            ts = list(tel)
            for key, what, colour, lw in parts:
                ax_u.semilogy(ts, [max(tel[t][key], 1e-4) for t in ts], "-", color=colour, lw=lw, label=what)
            ax_c.plot(ts, [tel[t]["c"] for t in ts], style, color="C4", label="c" + suffix)
        nopin = secs(reformed(runs[1][0])) if len(runs) > 1 else "-"
        print(f"| {label} | {secs(reformed(runs[0][0]))} | {nopin} |")
        axes[0][col].set_title(label, fontsize=10)
        ax_e.axhline(0.5, color="grey", lw=0.8)
        ax_e.set_ylim(1e-3, 50)
        axes[1][col].set_ylim(1e-3, 30)
        axes[2][col].set_ylim(1e-3, 30)
        ax_c.set_xlabel("time since the kill (s)")
        ax_c.set_xlim(-1, 20)
        for row in axes:
            row[col].grid(alpha=0.3)
        if col == len(cases) - 1:
            ax_e.legend(fontsize=7)
            axes[1][col].legend(fontsize=7)
            ax_c.legend(fontsize=7)
    axes[0][0].set_ylabel("survivors' max error (m)")
    axes[1][0].set_ylabel("command parts (m/s²)\nsurvivors' mean |.|")
    axes[2][0].set_ylabel("the same,\nreform_pin = false")
    axes[3][0].set_ylabel("coupling gain c\n(survivors' mean)")
    fig.suptitle("re-forming after a kill (fire6: UAV 6 at 50 s; loss3: UAV 3 at 60 s); "
                 "dashed: the robust protocol with reform_pin = false")
    fig.tight_layout()
    fig.savefig(a.reform, dpi=90)
    print(f"figure written to {a.reform}", file=sys.stderr)


def fmt(x):
    if not math.isfinite(x) or x > 1e3:
        return "diverges"
    return f"{x:.3f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "orchestrator"))
    ap.add_argument("--out", default=None)
    ap.add_argument("--reform", default=None, help="draw the re-formation figure to this PNG instead")
    a = ap.parse_args()
    out = a.out or tempfile.mkdtemp(prefix="control-study-")
    os.makedirs(out, exist_ok=True)
    if a.reform:
        reform_figure(a, out)
        return
    print("| control period | law | radio delay (periods) | max error [45, 50) s | max error [95, 100) s "
          "| re-formed after the kill (s) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for period in ["0.001", "0.005", "0.01", "0.02", "0.05"]:
        for law in ["adaptive", "robust"]:
            for delay in [0, 1]:
                run = fly(a.bin, out, "fire6", "0.001", period, law, delay)
                label = "paper" if law == "adaptive" else "robust"
                late = window_max(run, 95, 100)
                print(f"| {float(period) * 1000:g} ms | {label} | {delay} | {fmt(window_max(run, 45, 50))} "
                      f"| {fmt(late)} | {reform_cell(run, late)} |")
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
