"""Plain ``pip install`` of the ROS-free parts of turbswim_ros.

The ROS 2 package (messages, nodes, executables) is built by colcon from
``package.xml``/``CMakeLists.txt`` (build type ``ament_cmake``, which ignores
this file). This file serves users who only want the physics and learning
core, the MCAP log I/O and the report code, without ROS 2:

    pip install .
    python -c "import turbswim_ros.core"
"""

from setuptools import find_packages, setup

setup(
    name="turbswim_ros",
    version="0.1.0",
    description="Smart microswimmers learning to navigate 2D/3D turbulence (ROS-free core: physics, "
                "Q-learning, statistics, MCAP logs)",
    long_description=open("README.md", encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    license="BSD-3-Clause",
    python_requires=">=3.10",
    packages=find_packages(include=["turbswim_ros", "turbswim_ros.core*", "turbswim_ros.io*",
                                    "turbswim_ros.report*"]),
    install_requires=["numpy>=1.26", "scipy>=1.11", "pyfftw>=0.13", "numba>=0.58", "pyyaml>=6",
                      "mcap>=1.1", "mcap-ros2-support>=0.5"],
    extras_require={"report": ["matplotlib>=3.8"], "test": ["pytest>=8"]},
)
