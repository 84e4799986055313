"""turbswim_ros: smart microswimmers navigating 2D/3D turbulence, as a ROS 2 package.

Reproduces Alageshan, Verma, Bec & Pandit, *Machine learning strategies for
path-planning microswimmers in turbulent flows*. The physics and learning core
(:mod:`turbswim_ros.core`) is plain numpy/scipy; the ROS 2 nodes
(:mod:`turbswim_ros.nodes`) only translate messages.
"""

__version__ = "0.1.0"
