# Runs the demo graph in one container (each node still its own process, talking over DDS).
#   docker compose -f docker/compose.yaml up --build
services:
  demo:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: haptic-glance:jazzy
    environment:
      ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"
      ROS_AUTOMATIC_DISCOVERY_RANGE: "${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
    command: ["ros2", "launch", "haptic_bringup", "demo.launch.py"]
    ipc: host   # Fast DDS shared-memory transport between the node processes
