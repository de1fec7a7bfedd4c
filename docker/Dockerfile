# haptic-glance on a normal apt ROS 2 Jazzy install (Ubuntu 24.04, Python 3.12, CPU torch).
# Not built on the development machines (no Docker engine there): kept small and correct by
# reading. Build from the repository root:  docker compose -f docker/compose.yaml build
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive PIP_NO_CACHE_DIR=1 MUJOCO_GL=egl

RUN apt-get update && apt-get install -y --no-install-recommends \
      python3-pip python3-venv python3-yaml python3-numpy python3-pytest \
      ros-jazzy-rosidl-default-generators libegl1 libgl1 \
    && rm -rf /var/lib/apt/lists/*

# A venv that sees apt's rclpy and numpy 1.x (apt ROS extensions are built against it), with
# the Python deps from requirements-python.txt minus numpy; CPU torch from PyTorch's index.
COPY requirements-python.txt /tmp/requirements-python.txt
RUN python3 -m venv --system-site-packages /opt/venv \
    && grep -v '^numpy' /tmp/requirements-python.txt | sed 's/^torch==.*/torch==2.13.0+cpu/' \
       > /tmp/req.txt \
    && /opt/venv/bin/pip install --extra-index-url https://download.pytorch.org/whl/cpu \
       -r /tmp/req.txt
ENV PATH=/opt/venv/bin:$PATH

WORKDIR /ws
COPY ros_ws/src ./src
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --packages-skip tf2_msgs \
       --cmake-args -DPython3_EXECUTABLE=/opt/venv/bin/python -DBUILD_TESTING=OFF

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "haptic_bringup", "demo.launch.py"]
