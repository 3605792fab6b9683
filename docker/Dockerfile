# uav-duel on a full ROS 2 Jazzy install: the distribution's own ROS, colcon, `ros2 run` and `ros2 launch`.
# Built by the same setup/setup.sh as the pip path, in its "system ROS" mode (UAV_DUEL_ROS=system):
# the ros-jazzy-*/colcon pins of setup/requirements.txt are skipped, everything else is installed from
# the same file. Not built or run on the project's CI machines (they have no Docker engine).
FROM ros:jazzy-ros-base

ENV DEBIAN_FRONTEND=noninteractive \
    UAV_DUEL_ROS=system \
    UAV_DUEL_VENV=/opt/uav_duel/venv \
    PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-venv python3-pip ros-jazzy-visualization-msgs ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /uav_duel
COPY . /uav_duel
RUN bash -c "source /opt/ros/jazzy/setup.bash && bash setup/setup.sh"

# The keyrings' mount points (compose.yaml: one volume per service), owned by the unprivileged user every
# service runs as (uid 1000, the base image's `ubuntu`): a fresh named volume takes this ownership and mode.
RUN install -d -o 1000 -g 1000 -m 700 /keys \
    && for s in arena learner adv1 adv2 adv3 agt1 agt2 agt3; do install -d -o 1000 -g 1000 -m 700 /keys/$s; done

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "run", "uav_duel_sim", "arena"]
