# rosdep rules for the keys of package.xml that ros/rosdistro's rosdep/python.yaml does not
# define (checked at rosdistro 8468e88, 2026-08: no rule installs the osqp Python module, the
# osqp_vendor package being the C library; none names contourpy, which Debian and Ubuntu
# package as python3-contourpy). Use it with
#   echo "yaml file://$PWD/rosdep/cfs_planner.yaml" | \
#       sudo tee /etc/ros/rosdep/sources.list.d/50-cfs-planner.list && rosdep update
# The format is python.yaml's, so the rule can move upstream as it is.
python3-osqp-pip:
  debian:
    pip:
      packages: [osqp]
  fedora:
    pip:
      packages: [osqp]
  osx:
    pip:
      packages: [osqp]
  ubuntu:
    pip:
      packages: [osqp]
python3-contourpy:
  debian: [python3-contourpy]
  fedora: [python3-contourpy]
  osx:
    pip:
      packages: [contourpy]
  ubuntu: [python3-contourpy]
