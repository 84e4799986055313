"""Physics and learning core: plain numpy/scipy/numba, never rclpy.

Everything here is vectorised over all swimmers and shared by 2D and 3D.
"""
