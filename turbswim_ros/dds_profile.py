"""The Fast DDS profile of the node graph: a participant lease longer than a node may pause.

Fast DDS drops a participant it has not heard from for its lease duration
(20 s by default): its peers unmatch its readers, and a reliable volatile
sample sent meanwhile never reaches it once it runs again (a SIGSTOP, a
swapped-out or overloaded machine; ``tests/test_pause.py``). ``launch_graph``
and the launch files give every node a profile whose lease is
``2·graph.timeout_s`` (at least 20 s) through ``FASTDDS_DEFAULT_PROFILES_FILE``,
unless the user set that variable already. No ROS import.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DDS_PROFILE_NAME", "PROFILE_VARIABLE", "profile_environment", "write_dds_profile"]

#: The environment variable Fast DDS reads its default profiles from.
PROFILE_VARIABLE = "FASTDDS_DEFAULT_PROFILES_FILE"
DDS_PROFILE_NAME = "fastdds_profile.xml"
DDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by turbswim_ros (launch_graph, the launch files): a paused node (SIGSTOP, a loaded
     machine) stays matched while its pause is shorter than graph.timeout_s, so no reliable
     volatile sample is lost. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="turbswim_graph" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>{lease}</sec></leaseDuration>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def write_dds_profile(folder: Path, timeout_s: float) -> Path:
    """``folder/fastdds_profile.xml``: the participants' lease duration ``2·graph.timeout_s`` (≥ 20 s,
    Fast DDS's default). With the default 20 s, a node paused longer than that is
    declared gone by its peers, its readers unmatched, and a volatile sample sent
    meanwhile never reaches it after SIGCONT (``tests/test_pause.py``)."""
    path = folder / DDS_PROFILE_NAME
    path.write_text(DDS_PROFILE.format(lease=max(20, int(2 * timeout_s) + 1)), encoding="utf-8")
    return path


def profile_environment(path: Path) -> dict[str, str]:
    """``{PROFILE_VARIABLE: path}`` for the nodes, or nothing when the user set a profile of their own."""
    return {} if os.environ.get(PROFILE_VARIABLE) else {PROFILE_VARIABLE: str(Path(path).resolve())}
