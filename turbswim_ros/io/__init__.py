"""ROS-free input/output: MCAP logs in the ROS 2 profile (no rclpy import here, a test checks).

* :mod:`.msg_schema` - ``ros2msg`` schema text of a message type, as rosbag2 builds it;
* :mod:`.mcap_log` - :class:`McapLogger`, crash-safe writer of serialized (CDR) messages;
* :mod:`.mcap_read` - :func:`read_messages`, :func:`summary`, :func:`recover`: reading
  back, decoding with ``mcap-ros2-support``, recovering damaged files.

See ``docs/mcap.md`` for the file layout and how to open a log in other tools.
"""

from .mcap_log import McapLogger, install_finish_on_signals, offered_qos_profiles_yaml
from .mcap_read import (
    ForeignMcapError,
    LoggedMessage,
    LogSummary,
    McapError,
    McapLog,
    NotMcapError,
    RecoveryReport,
    check_ros2_profile,
    read_messages,
    read_parameters,
    recover,
    summary,
)
from .msg_schema import MessageDefinitionError, schema_text, type_name_from_short, type_name_to_short

__all__ = [
    "ForeignMcapError", "LogSummary", "LoggedMessage", "McapError", "McapLog", "McapLogger",
    "MessageDefinitionError", "NotMcapError", "RecoveryReport", "check_ros2_profile",
    "install_finish_on_signals", "offered_qos_profiles_yaml", "read_messages", "read_parameters",
    "recover", "schema_text", "summary", "type_name_from_short", "type_name_to_short",
]
