# The hopper graph on the official ROS 2 Jazzy image: Ubuntu 24.04, Python 3.12, ROS 2 from apt.
# Build from the repository root:   docker build -f docker/Dockerfile -t hopper-gains:jazzy .
# Run the graph (ros2 launch):      docker run --rm -it hopper-gains:jazzy
# docker/README.md says what of this file is tested and what is not.
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# pip; a compiler and the Python headers, because pybullet 3.2.7 has no wheel for Python 3.12 on PyPI and is built
# from its sdist (minutes); and the apt copies of the Python packages that ROS itself uses (most are in the base
# image already; naming them makes the choice explicit): these come from apt, not from the lock (filter below).
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-pip build-essential python3-dev \
        python3-numpy python3-yaml python3-setuptools python3-packaging python3-pyparsing python3-dateutil \
    && rm -rf /var/lib/apt/lists/*

# The Python dependencies: the repository's pinned lock, filtered. Left out, case-insensitively:
#   ros-*                 the PyPI ROS 2 wheels (ros-jazzy-rclpy and the 76 ros-* wheels of the lock); this
#                         image has ROS 2 from apt in /opt/ros/jazzy.
#   numpy                 kept at apt's 1.26.4: the apt message packages' C extensions (sensor_msgs, nav_msgs, ...)
#                         are compiled against NumPy 1.x and NumPy 2 refuses to load such modules. The project uses
#                         no NumPy-2-only API, and scipy 1.17.1 (numpy>=1.26.4) and the others accept 1.26.4.
#   PyYAML                apt's 6.0.1: what ros2 launch and rclpy's tools use; the project needs only safe_load.
#   setuptools, wheel     apt's: colcon builds the ament_python packages with the system setuptools (the lock
#                         pins setuptools 65.5.0 for the project's own venv only).
#   colcon-*, catkin-pkg, empy, lark-parser, argcomplete, distlib, docutils, notify2
#                         the build tool chain and ROS's code generators, from apt in this image.
#   packaging, pyparsing, python-dateutil
#                         apt's satisfy matplotlib (>=20, >=3, >=2.7); a second copy would shadow ROS's.
#   pytest*, coverage, hypothesis, iniconfig, pluggy, Pygments, sortedcontainers, ruff, rosbags, apsw,
#   backports.zstd, ruamel.yaml
#                         test and lint tools (rosbags, with what only it needs, reads bags in a test): this image
#                         runs the graph, not the test suite.
#   ray, optuna and what only they need (pandas, pyarrow, pydantic, SQLAlchemy, requests, ...)
#                         the optional Ray extra (experiments on a cluster, docs/distributed.md): this image runs
#                         the graph; ray needs a newer packaging than apt's.
# Everything else (pybullet, scikit-learn, scipy, matplotlib, cma, gymnasium, tqdm, mcap, ...) is installed at
# its locked version with --no-deps (the lock is complete; tests/test_launch_file.py checks that every kept
# package's requirements are kept or come from apt) and --ignore-installed (pip never removes apt's files; a
# kept package that apt also has, e.g. typing_extensions, shadows it from /usr/local). Ubuntu 24.04's pip refuses
# to install into the system Python (PEP 668): --break-system-packages is the deliberate choice here rather than
# a venv, because colcon-built executables start with #!/usr/bin/python3, which would not see a venv's packages;
# in a single-purpose image the apt packages that ROS relies on stay untouched, as listed above.
COPY requirements.txt /tmp/requirements.txt
RUN grep -v -i -E '^(ros-|numpy==|pyyaml==|setuptools==|wheel==|colcon-|catkin-pkg==|empy==|lark-parser==|argcomplete==|distlib==|docutils==|notify2==|packaging==|pyparsing==|python-dateutil==|pytest|coverage==|hypothesis==|iniconfig==|pluggy==|pygments==|sortedcontainers==|ruff==|rosbags==|apsw==|backports\.zstd==|ruamel\.yaml==|ray==|optuna==|alembic==|annotated-types==|attrs==|certifi==|charset-normalizer==|click==|colorlog==|filelock==|fsspec==|idna==|jsonschema==|jsonschema-specifications==|mako==|markupsafe==|msgpack==|pandas==|protobuf==|pyarrow==|pydantic==|pydantic_core==|referencing==|requests==|rpds-py==|sqlalchemy==|tensorboardx==|typing-inspection==|urllib3==)' \
        /tmp/requirements.txt > /tmp/requirements.docker.txt \
    && pip install --break-system-packages --no-cache-dir --no-deps --ignore-installed -r /tmp/requirements.docker.txt

# The workspace, built with colcon against /opt/ros/jazzy (egg-info left by editable installs is dropped).
WORKDIR /ws
COPY ros_ws/src /ws/src
RUN find src -name '*.egg-info' -prune -exec rm -rf {} + \
    && source /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths src \
    && rm -rf build log

# Fail the build, not the first run: the dependencies import, a ROS message with NumPy arrays serialises (the
# NumPy ABI of the apt message packages), the nodes' modules import, and ros2 launch loads the launch file.
RUN source install/setup.bash \
    && python3 -c "import numpy, yaml, pybullet, sklearn, scipy, matplotlib, cma, gymnasium, tqdm, mcap_ros2.writer; \
from rclpy.serialization import serialize_message; from nav_msgs.msg import Odometry; serialize_message(Odometry()); \
import hopper_sim.sim_node, raibert_controller.controller_node, q_scheduler.scheduler_node; \
print('numpy', numpy.__version__, 'pybullet', pybullet.__file__)" \
    && ros2 launch --show-args hopper_bringup hopper.launch.py

# DDS stays inside the container (or the host, with --network host) unless the caller sets otherwise.
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST PYTHONUNBUFFERED=1
ENTRYPOINT ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && exec \"$@\"", "--"]
CMD ["ros2", "launch", "hopper_bringup", "hopper.launch.py"]
