"""Console entry points (``python -m turbswim_ros.cli.<name>``)."""
