# rosdep keys package.xml uses that ros/rosdistro's rosdep/python.yaml does not define
# (checked against rosdistro 8468e88, 2026-08-22).  Register this file once, then
# `rosdep install --from-paths src --ignore-src -y` resolves them too:
#   echo "yaml file://$PWD/requirements/rosdep.yaml" \
#     | sudo tee /etc/ros/rosdep/sources.list.d/50-rotor-pendulum.list && rosdep update
# Or skip them (`rosdep install ... --skip-keys python3-mcap-pip`) and
# `pip install 'mcap>=1.6,<2'` (requirements/base.txt; the version rosdep cannot state).
# Laid out as rosdistro's own pip keys (python3-rosbags-pip).
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  osx:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
