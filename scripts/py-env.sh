#!/usr/bin/env bash
# The Python environment of the tests that check the project against implementations it did
# not write (tests/python/requirements.txt: the eclipse-zenoh client). Creates or refreshes
# target/py-venv from PyPI and prints its python's path; quick when it is already in place.
# Usage: scripts/py-env.sh
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/py-venv
req=tests/python/requirements.txt
stamp=$venv/.requirements
if [[ ! -x $venv/bin/python ]] || ! cmp -s "$req" "$stamp"; then
    python3 -m venv "$venv" >&2
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req" >&2
    cp "$req" "$stamp"
fi
echo "$PWD/$venv/bin/python"
