#!/usr/bin/env bash
# Create .venv (if missing) and install the pinned requirements into it.
# Usage: tools/make_venv.sh [python3.11]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
python="${1:-python3}"
venv="$root/.venv"

if ! "$python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
  echo "error: '$python' is not Python 3.11 (the ROS 2 Jazzy wheels are cp311)." >&2
  echo "       Run 'make PYTHON=/path/to/python3.11 ...'." >&2
  exit 1
fi
if [ ! -x "$venv/bin/python" ]; then
  echo "==> creating $venv"
  "$python" -m venv "$venv"
fi
echo "==> installing requirements.txt into .venv (first time: about a minute)"
start=$SECONDS
# pip's find-links/extra-index warnings on this kind of machine are noise; keep real errors.
"$venv/bin/python" -m pip install --disable-pip-version-check -q -r "$root/requirements.txt" \
  2> >(grep -v "^WARNING: Location '" >&2)
echo "==> requirements installed in $((SECONDS - start)) s"
