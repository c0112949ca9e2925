#!/usr/bin/env bash
# Build .venv-noetic: the Jackal's Python stack (ROS Noetic on Ubuntu 20.04) for the tests that
# need no ROS. Python 3.8 is taken from `python3.8` on PATH or from pyenv; the libraries are the
# pins of requirements-noetic.txt (numpy 1.17.4, scipy 1.3.3, rosbags 0.9.x, ...). Idempotent.
# Exit status: 0 ready, 3 no Python 3.8 on this machine (the caller prints "skipped"), else error.
set -eo pipefail
cd "$(dirname "$0")/.."
say() { printf '[noetic] %s\n' "$*"; }
VENV=.venv-noetic

is38() { [ -n "$1" ] && "$1" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 8) else 1)' 2>/dev/null; }
find38() {
  local c
  for c in "${PYTHON38:-}" "$(command -v python3.8 2>/dev/null || true)"; do
    if is38 "$c"; then echo "$c"; return 0; fi
  done
  local root
  root=$(pyenv root 2>/dev/null || echo "${PYENV_ROOT:-$HOME/.pyenv}")
  for c in "$root"/versions/3.8*/bin/python3.8; do
    if is38 "$c"; then echo "$c"; return 0; fi
  done
  return 1
}

if [ ! -x "$VENV/bin/python" ] || ! is38 "$VENV/bin/python"; then
  if ! PY38=$(find38); then
    exit 3
  fi
  rm -rf "$VENV"
  say "creating $VENV from $PY38 ($("$PY38" --version 2>&1))"
  "$PY38" -m venv "$VENV"
fi

stamp=$VENV/.fgddf-pip-stamp
want=$(sha1sum requirements-noetic.txt | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  say "installing the Noetic pins: $(grep -v '^#' requirements-noetic.txt | tr '\n' ' ')"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r requirements-noetic.txt \
    2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
  echo "$want" > "$stamp"
fi
# the package itself, without setup.py (which needs catkin_pkg, never pip-installed): a .pth
# entry for the repository root and a console script
site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
echo "$PWD" > "$site/fgddf_ros_src.pth"
cat > "$VENV/bin/fgddf" <<EOS
#!$PWD/$VENV/bin/python
import sys
from fgddf_ros.programs.cli import main
sys.exit(main())
EOS
chmod +x "$VENV/bin/fgddf"
say "ready ($("$VENV/bin/python" -c 'import sys, numpy, scipy, rosbags.rosbag1, yaml; print("Python %d.%d.%d, numpy %s, scipy %s, PyYAML %s" % (sys.version_info[:3] + (numpy.__version__, scipy.__version__, yaml.__version__)))'))"
