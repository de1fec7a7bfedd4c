#!/usr/bin/env bash
# Build ros_ws with colcon inside .venv (ROS 2 Jazzy from PyPI wheels).
# Under an apt ROS install, plain `source /opt/ros/jazzy/setup.bash && colcon build` is enough;
# the wheel include-path fix below is passed from here so the packages' CMakeLists stay clean.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"
python="$(command -v python)"
py_include="$(python -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_include="$(python -c 'import numpy; print(numpy.get_include())')"

cd "$root/ros_ws"
echo "==> colcon build (ros_ws)"
start=$SECONDS
colcon build --symlink-install --event-handlers console_direct- "$@" \
  --cmake-args \
    "-DPython3_EXECUTABLE=$python" \
    "-DCMAKE_PROJECT_INCLUDE=$root/tools/cmake/ros_wheels_include_fix.cmake" \
    "-D_HG_PY_INCLUDE=$py_include" \
    "-D_HG_NUMPY_INCLUDE=$np_include" \
    -DBUILD_TESTING=OFF
echo "==> workspace built in $((SECONDS - start)) s"
