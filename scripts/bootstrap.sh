# Sourced by demo.sh and test.sh: make .venv (Python 3.11) hold the package and its deps.
# Re-installs only when requirements.txt, setup.py or this file changed since the last run.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null || PYTHON=python3
if [ ! -x "$VENV/bin/python" ]; then
  echo "bootstrap: creating $VENV" >&2
  "$PYTHON" -m venv "$VENV"
fi
stamp="$VENV/.grasp_bmi_ros-installed"
wanted="$(cat "$ROOT/requirements.txt" "$ROOT/setup.py" "${BASH_SOURCE[0]}" | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$stamp" 2>/dev/null)" != "$wanted" ]; then
  echo "bootstrap: installing dependencies into $VENV (a few minutes the first time)" >&2
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$ROOT/requirements.txt"
  # --use-pep517: an older pip (23.0 with Debian's python3.11) would otherwise fall back
  # to `setup.py develop`, which obeys setup.cfg's ament script_dir and leaves grasp-bmi
  # and grasp_planner in .venv/lib/grasp_bmi_ros instead of .venv/bin.
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    --use-pep517 -e "$ROOT"
  echo "$wanted" > "$stamp"
fi
export PATH="$VENV/bin:$PATH"
# rclpy writes logs under ~/.ros/log unless told otherwise; keep them in the tree.
export ROS_LOG_DIR="${ROS_LOG_DIR:-$ROOT/log/ros}"
