#!/usr/bin/env python3
"""Writes a copy of a mission that flies only the given seconds, without its faults, random
kills and expectations (they would lie outside the shorter mission). Missions name no other
files, so the copy can live anywhere. Used by bench.sh and pgo.sh.

usage: scripts/shorten_mission.py MISSION.toml SECONDS OUT.toml
"""
import re
import sys

if len(sys.argv) != 4:
    sys.exit(__doc__.strip().splitlines()[-1])
src, seconds, dst = sys.argv[1:]
try:
    float(seconds)
except ValueError:
    sys.exit(f"shorten_mission.py: {seconds!r} is not a number of seconds")
text = open(src).read()
if not re.search(r"(?m)^duration = ", text):
    sys.exit(f"shorten_mission.py: {src} has no `duration = ` line to shorten")
blocks = re.split(r"(?m)^(?=\[)", text)
keep = [b for b in blocks if not re.match(r"\[\[(faults|expect)\]\]|\[random_kills\]", b)]
out = re.sub(r"(?m)^duration = .*$", f"duration = {seconds}", "".join(keep))
open(dst, "w").write(out)
