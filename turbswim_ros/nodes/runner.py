"""What every node of the graph shares: start-up, bounded waits, signals, exit status.

:class:`GraphNode` is an rclpy ``Node`` with its own ``SingleThreadedExecutor``
(``EventsExecutor`` hangs in these wheels, ``shared/notes/ros2-from-pypi.md``)
and a manual spin loop: a node's ``run()`` is plain sequential code (publish,
then :meth:`GraphNode.spin_until` the messages the protocol needs), which
keeps the lockstep protocol readable as the sequence diagram in
``docs/protocol.md``. Every wait is bounded by ``graph.timeout_s``: a node
whose peer vanished exits with an error that names what it waited for,
instead of hanging forever.

Signals: rclpy is initialised without its own handlers; SIGINT and SIGTERM set
a flag that the spin loop checks at every turn (at most 50 ms later), so a
node stops at a safe point (the learner finishes its MCAP file there, never
in the middle of a record). A second signal raises ``KeyboardInterrupt`` at
once.

Input from outside (:meth:`GraphNode.subscribe`): every subscription is raw
and its callback guarded, so bytes that do not deserialize and messages a
check refuses are counted per topic and reason
(:class:`~turbswim_ros.nodes.input_checks.Rejections`, the node's closing line)
and never raised: no message can crash a node.

Exit status (``launch_graph`` reports it): 0 done or stopped by a signal,
1 runtime error (timeout, lost peer), 2 invalid parameter (the message names
the parameter and its allowed range).

Orphans (:mod:`turbswim_ros.lifetime`). A node started by ``launch_graph``
asks the kernel for a notice (SIGHUP) when the launcher dies, even by
SIGKILL, so it stops at its next safe point instead of waiting for peers that
will never come; the notice, repeated once per launcher thread, never
escalates like a second Ctrl-C. Once a node's work is done, SIGINT and SIGTERM get their default action
back and the exit is bounded (``lifetime.guard_exit``).
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import time
import traceback
from contextlib import contextmanager
from typing import Any, Callable, Hashable, Iterable, Mapping, Sequence

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from ..core.iteration import ProtocolError
from ..core.params import ParameterError
from ..core.run_file import qualified
from ..io.cdr import MessageEncoder
from ..lifetime import PARENT_DEATH_SIGNAL, die_with_parent, guard_exit, release_orphan_watchdog
from ..topics import FLOW_SOLVER_NODE, shard_node_name
from .graph_io import Rejected
from .input_checks import Rejections
from .senders import PinConflict, SenderPin, gid_of

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_PARAMETER = 2

_POLL_S = 0.05
DISCOVERY_GRACE_S = 10.0
"""Least seconds a start-up wait gives a producer it has never seen in the ROS graph to appear."""
READER_DEPTH = 1000
"""Least history depth of every subscription (:meth:`GraphNode.subscribe`)."""



class GraphError(RuntimeError):
    """The node cannot go on (a timeout, a lost peer); it exits with status 1 and this text."""


class WaitTimeout(GraphError):
    """A bounded wait (:meth:`GraphNode.spin_until`) ran out: what was awaited never came."""


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived: the node stops at the next safe point."""


class StopFlag:
    """Set by the signal handlers; read by the spin loop.

    A second SIGINT/SIGTERM (a person who will not wait) raises
    ``KeyboardInterrupt`` at once, except inside :meth:`shielded` (the
    finishing of a log, milliseconds), where it is acted on when the block
    ends. The launcher's death (:meth:`parent_died`) never escalates: its
    notice may come several times (:mod:`turbswim_ros.lifetime`).
    """

    def __init__(self) -> None:
        self.signal: int | None = None
        self._shielded = 0
        self._pending = False
        self.node: Any = None          # the GraphNode built with this flag, even one whose __init__ raised

    def __bool__(self) -> bool:
        return self.signal is not None

    def handler(self, signum: int, frame: Any) -> None:
        if self.signal is None:
            self.signal = signum
        elif self._shielded:
            self._pending = True
        else:
            raise KeyboardInterrupt

    def parent_died(self) -> None:
        """The launcher is gone: stop at the next safe point (like a first Ctrl-C)."""
        if self.signal is None:
            self.signal = PARENT_DEATH_SIGNAL

    @contextmanager
    def shielded(self):
        """A block that a second signal does not cut short (it raises ``KeyboardInterrupt`` after)."""
        self._shielded += 1
        try:
            yield
        finally:
            self._shielded -= 1
        if self._pending and not self._shielded:
            self._pending = False
            raise KeyboardInterrupt


class GraphNode(Node):
    """A node of the graph: one executor, bounded waits, a stop flag."""

    def __init__(self, name: str, stop: StopFlag, **kwargs: Any) -> None:
        super().__init__(name, automatically_declare_parameters_from_overrides=True, **kwargs)
        self.stop = stop
        stop.node = self               # run_node destroys it even if a subclass's __init__ raises
        self.executor_ = SingleThreadedExecutor(context=self.context)
        self.executor_.add_node(self)
        self.timeout_s = 60.0
        self.startup_timeout_s = 3600.0
        self.rejections = Rejections()
        self.seconds: dict[str, float] = {"wait": 0.0}    # wall time per activity (see timings())
        self.sender: Hashable = None                     # role of the publisher being handled
        self._pins: list[tuple[SenderPin, Callable[[list], None]]] = []
        self._conflict = ""                              # a PinConflict: the node stops at its next spin
        self._encoder = MessageEncoder()                 # canonical CDR bytes of what it sends (send())

    # -- waiting -------------------------------------------------------
    def spin_once(self, timeout: float = _POLL_S) -> None:
        """Run the callbacks ready now (or wait up to ``timeout`` s for one)."""
        self.executor_.spin_once(timeout_sec=timeout)
        for pin, decide in self._pins:              # messages held until their publisher is named
            if pin.waiting and not self._conflict:
                try:
                    decide(pin.release())
                except PinConflict as exc:
                    self._conflict = str(exc)
        if self._conflict:
            raise GraphError(self._conflict)
        if self.stop:
            raise Interrupted

    def spin_until(self, ready: Callable[[], bool], what: str | Callable[[], str],
                   timeout: float | None = None) -> float:
        """Spin until ``ready()``; :class:`GraphError` naming ``what`` after ``timeout`` s (graph.timeout_s).

        ``what`` may be a function, called at the timeout (to say what is still missing then).
        """
        limit = self.timeout_s if timeout is None else timeout
        start = time.monotonic()
        deadline = start + limit
        while not ready():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                text = what() if callable(what) else what
                raise WaitTimeout(f"timed out after {limit:g} s (graph.timeout_s) waiting for {text}")
            self.spin_once(min(_POLL_S, remaining))
        waited = time.monotonic() - start
        self.seconds["wait"] += waited
        return waited

    def wait_for_start(self, ready: Callable[[], bool], what: str | Callable[[], str],
                       producers: Callable[[], Iterable[str]] = lambda: (FLOW_SOLVER_NODE,)) -> None:
        """Like :meth:`spin_until`, for a run's first message, which comes only once its producers
        have started (the flow solver builds its flow first: a first run with ``run.flow_state:
        auto`` spins it up, minutes; a shard then builds its swimmers and meets the learner).

        While every node named by ``producers()`` (default: the flow solver; the flow solver's
        own first wait names the shards still missing) is in the ROS graph the wait goes on,
        with a line every ``graph.timeout_s``, up to ``graph.startup_timeout_s``; when one is
        absent for ``graph.timeout_s`` it fails as :meth:`spin_until` does, naming what was missing.
        A producer never seen yet gets at least :data:`DISCOVERY_GRACE_S` from the start of the
        wait to appear: nodes started together on a loaded machine once took longer than a short
        ``graph.timeout_s`` (2.5 s) to discover each other.
        """
        start = time.monotonic()
        seen: set[str] = set()
        while True:
            try:
                self.spin_until(ready, what)
                return
            except WaitTimeout:                   # (a pin conflict or any other error: raised)
                waited = time.monotonic() - start
                names, expected = set(self.get_node_names()), list(producers())
                seen |= names & set(expected)
                absent = set(expected) - names
                if absent and absent.isdisjoint(seen) and waited < min(DISCOVERY_GRACE_S, self.startup_timeout_s):
                    continue                      # never discovered yet: a moment more
                if not expected or not names.issuperset(expected) or waited >= self.startup_timeout_s:
                    raise
                text = what() if callable(what) else what
                who = ("the flow solver is up (spinning up its flow?)" if expected == [FLOW_SOLVER_NODE]
                       else f"{', '.join(expected)} {'is' if len(expected) == 1 else 'are'} up (still starting?)")
                self.get_logger().info(f"still waiting for {text}: {who}, {waited:.0f} s so far "
                                       f"(graph.startup_timeout_s = {self.startup_timeout_s:g})")

    @contextmanager
    def timed(self, activity: str):
        """Add the wall time of the block to ``seconds[activity]`` (where a node's time goes)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[activity] = self.seconds.get(activity, 0.0) + time.perf_counter() - start

    def reset_timings(self) -> None:
        self.seconds = {name: 0.0 for name in self.seconds}

    def timings(self) -> str:
        """``activity s, ...`` for the node's closing log line (read by bench/graph.py)."""
        return "time: " + ", ".join(f"{name} {value:.2f} s" for name, value in self.seconds.items())

    def spin_for(self, seconds: float) -> None:
        """Keep serving callbacks for ``seconds`` (e.g. to collect stragglers at the end)."""
        deadline = time.monotonic() + seconds
        while (remaining := deadline - time.monotonic()) > 0:
            self.spin_once(min(_POLL_S, remaining))

    def wait_matched(self, endpoints: Iterable[tuple[Any, str]],
                     producers: Callable[[], Iterable[str]] | None = None) -> None:
        """Wait until each publisher has a subscriber and each subscription a publisher.

        Volatile reliable messages sent before a match are lost, so a node
        starts the lockstep only when every topic it talks on is connected.
        ``producers``: the graph nodes that own the peers' endpoints; while they
        are all in the ROS graph the wait goes on as in :meth:`wait_for_start`
        (a loaded machine's discovery can take longer than ``graph.timeout_s``),
        else it fails after ``graph.timeout_s``.
        """
        for endpoint, peer in endpoints:
            count = (endpoint.get_subscription_count if hasattr(endpoint, "get_subscription_count")
                     else endpoint.get_publisher_count)
            what = f"{peer} on {endpoint.topic_name} (no matching endpoint)"
            if producers is None:
                self.spin_until(lambda: count() >= 1, what)
            else:
                self.wait_for_start(lambda: count() >= 1, what, producers)

    def wait_all_acked(self, publishers: Sequence[Any], timeout: float = 5.0) -> None:
        """Before exiting: let reliable publishers deliver what they sent (bounded)."""
        from rclpy.duration import Duration

        for publisher in publishers:
            try:
                publisher.wait_for_all_acked(Duration(seconds=timeout))
            except Exception:                   # a peer that already left: nothing to deliver
                pass

    # -- input from outside ------------------------------------------------
    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[Any], None], qos: Any, *,
                  raw: bool = False, senders: Mapping[str, Hashable] | None = None) -> Any:
        """A subscription whose callback can never crash the node.

        The subscription is raw: the callback's argument is deserialized here
        (``raw=True``: the callback gets the bytes), so foreign bytes that do not
        deserialize, and any refusal by the callback (:class:`Rejected`,
        ``ProtocolError``, or another exception on absurd contents), are counted
        in :attr:`rejections` under ``topic`` and logged, never raised. An
        ``OSError`` is the node's own output failing (the learner's log on a
        full disk), not the message's fault: it is raised from the spin, so the
        run ends with one line naming the path, and nothing is counted as
        dropped. The reader keeps at least :data:`READER_DEPTH` messages.

        ``senders`` (node name -> role): only the publishers of these graph
        nodes are accepted (:class:`~.senders.SenderPin`; unless
        ``graph.pin_publishers`` is false); during the callback
        :attr:`sender` is the role of the message's publisher (e.g. its shard
        id, which a message's ``shard_id`` must match: :meth:`check_sender`).
        None: any publisher (a controller's topic).
        """
        from rclpy.qos import QoSProfile
        from rclpy.serialization import deserialize_message

        # A deep reader history: a burst of foreign messages must not push the real one out of a
        # KEEP_LAST(1) history before it is taken (durability, reliability: as given).
        qos = QoSProfile(history=qos.history, depth=max(qos.depth, READER_DEPTH),
                         reliability=qos.reliability, durability=qos.durability)

        def handle(data: bytes, role: Hashable) -> None:
            try:
                msg = data if raw else deserialize_message(data, msg_type)
            except Exception as exc:                  # foreign bytes: rclpy raises RMWError etc.
                self.drop(f"message on {topic}", f"unreadable ({type(exc).__name__}: {exc})", topic)
                return
            self.sender = role
            try:
                callback(msg)
            except (Rejected, ProtocolError) as exc:
                self.drop(f"message on {topic}", str(exc), topic)
            except OSError:                           # the node's own output failed (a full disk):
                raise                                 # not the message's fault; the run ends, one line
            except Exception as exc:                  # contents no check foresaw: refuse, say what
                self.drop(f"message on {topic}", f"invalid ({type(exc).__name__}: {exc})", topic)
            finally:
                self.sender = None

        if senders is None or not self.pins_publishers:
            return self.create_subscription(msg_type, topic, lambda data: handle(data, None), qos, raw=True)
        pin = SenderPin(topic, senders, self.get_publishers_info_by_topic)

        def decide(decisions: list) -> None:
            for data, role, reason in decisions:
                if reason is None:
                    handle(data, role)
                else:
                    self.drop(f"message on {topic}", f"foreign publisher: {reason}", topic)

        def offer(data: bytes, info: Any) -> None:
            try:
                decide(pin.offer(gid_of(info), data))
            except PinConflict as exc:                # raised from the spin loop (GraphError)
                self._conflict = self._conflict or str(exc)

        self._pins.append((pin, decide))
        return self.create_subscription(msg_type, topic, offer, qos, raw=True)

    # -- output ------------------------------------------------------------
    def send(self, publisher: Any, record: Mapping[str, Any]) -> bytes:
        """Publish a :mod:`turbswim_ros.io.records` dict as the project's canonical CDR bytes; return them.

        rclpy's serializer leaves alignment padding as the reused buffer had
        it; these bytes (``io.cdr.MessageEncoder``) have zero padding and nothing
        trailing, so no process memory reaches the wire or the learner's log,
        and the graph's payloads equal the engine's byte for byte.
        """
        cls = publisher.msg_type
        data = self._encoder.encode(f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}", record)
        publisher.publish(data)
        return data

    # -- parameters at run time (ros2 param set) ---------------------------
    def live_parameters(self) -> dict[str, Callable[[Any], None]]:
        """``{name: apply(value)}`` of the parameters this node can change while it runs (none here)."""
        return {}

    def guard_parameters(self) -> None:
        """From now on a ``ros2 param set`` applies a live parameter (checked against its declaration)
        or is refused with the reason; everything else is fixed for the run (the log records the
        values the run started with). Called once the node has declared its parameters."""
        from rcl_interfaces.msg import SetParametersResult

        from ..core.run_file import declarations

        live = self.live_parameters()

        def on_set(parameters: list) -> Any:
            for parameter in parameters:
                if parameter.name not in live:
                    return SetParametersResult(successful=False, reason=(
                        f"'{parameter.name}' is fixed for the run (the log records the values it started "
                        f"with); restart the node with -p {parameter.name}:=<value>"
                        + (f"; live here: {', '.join(sorted(live))}" if live else "")))
                section, _, key = parameter.name.partition(".")
                declared = {p.name: p for p in declarations(section)}[key]
                try:
                    declared.validate(parameter.value)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=qualified(exc, section))
            for parameter in parameters:
                live[parameter.name](parameter.value)
                self.get_logger().info(f"parameter {parameter.name} set to {parameter.value!r} (live)")
            return SetParametersResult(successful=True)

        self.add_on_set_parameters_callback(on_set)

    @property
    def pins_publishers(self) -> bool:
        """``graph.pin_publishers`` (declared by every node that reads the graph section; else True)."""
        name = "graph.pin_publishers"
        return bool(self.get_parameter(name).value) if self.has_parameter(name) else True

    def require_name(self, expected: str, flag: str = "") -> None:
        """``ParameterError`` unless this node is named ``expected``: the graph's peers accept its
        messages from a node of that name only (:mod:`.senders`); free with ``graph.pin_publishers`` false."""
        if self.pins_publishers and self.get_name() != expected:
            raise ParameterError(f"node name {self.get_name()!r} is invalid: this node must be named "
                                 f"{expected!r} (-r __node:={expected}{flag}); the graph accepts its "
                                 "messages from a node of that name only")

    def check_sender(self, shard_id: int) -> None:
        """:class:`Rejected` unless the message being handled comes from shard ``shard_id``'s node."""
        if isinstance(self.sender, int) and self.sender != shard_id:
            raise Rejected(f"shard_id {shard_id} sent by {shard_node_name(self.sender)}")

    @property
    def dropped(self) -> int:
        """Messages refused so far (all topics, all reasons)."""
        return self.rejections.total

    def drop(self, what: str, reason: str, topic: str) -> None:
        """Count (per topic and reason) and log a message from outside that is refused (never raised)."""
        self.rejections.count(topic, reason)
        if self.dropped <= 20 or self.dropped % 100 == 0:
            self.get_logger().warning(f"dropped {what}: {reason} ({self.dropped} dropped so far)")

    def closing_counts(self) -> str:
        """``N message(s) dropped (rejected: topic: reason n, ...)`` for the node's closing line
        (messages still held for a publisher the ROS graph never named are refused first)."""
        for pin, decide in self._pins:
            try:
                decide(pin.expire())
            except PinConflict:
                pass
        return f"{self.dropped} message(s) dropped (rejected: {self.rejections.text()})"

    def close(self) -> None:
        """Release what the node holds (subclasses extend)."""


def node_main(program: str, doc: str, factory: Callable[[StopFlag], Any],
              args: Sequence[str] | None = None) -> int:
    """A node executable's ``main``: ``--help`` (usage, no ROS started), else :func:`run_node`, then
    the process ends with its status (``os._exit``: no interpreter teardown after rclpy's).

    Only ``--help`` is a command-line option; everything else is a ROS argument
    (``--ros-args --params-file FILE -p name:=value -r __node:=name``).
    """
    import argparse

    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog=program, description=doc.strip().split("\n\n")[0],
        epilog="ROS arguments: --ros-args --params-file FILE [-p name:=value] [-r __node:=name]; "
               "parameters and protocol: docs/protocol.md")
    parser.parse_args(remove_ros_args(argv)[1:])
    status = run_node(program, factory, argv)
    # Every file is closed and rclpy is shut down: leave without the interpreter's teardown, whose
    # C++ destructors (rclpy, Fast DDS) once crashed a node that had exited cleanly (status -11
    # after a start-up error had been printed), turning exit 2 into a segfault.
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(status)


class _Tolerant:
    """A text stream whose writes never raise once its reader is gone (a killed launcher's pipe)."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except (BrokenPipeError, OSError, ValueError):
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def tolerate_lost_output() -> None:
    """Keep a node alive, and its shutdown path whole, when its stdout/stderr reader dies.

    ``launch_graph`` reads the nodes' output through pipes: when it is killed,
    a node's next line would raise ``BrokenPipeError`` (or, with SIGPIPE at its
    default, kill it), possibly between a launcher's death and the learner's
    finishing of its log. SIGPIPE is ignored and the streams swallow the error.
    """
    signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    sys.stdout, sys.stderr = _Tolerant(sys.stdout), _Tolerant(sys.stderr)


def run_node(program: str, factory: Callable[[StopFlag], Any], args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, build the node with ``factory(stop)``, call its ``run()``; return the exit status.

    ``ParameterError`` at start-up gives status 2 with the parameter's name and
    range on stderr; :class:`GraphError` status 1; a signal stops the node
    cleanly (status 0). ``close()`` always runs; once it has, the teardown of the node and of
    rclpy is bounded by :func:`~turbswim_ros.lifetime.guard_exit` (it can hang in DDS): past
    ``lifetime.TEARDOWN_S`` the process ends with the status it had earned. That clock stays
    armed when this returns: the caller ends the process (``node_main``: ``os._exit``).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if args is None else args)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop.handler)
    tolerate_lost_output()
    die_with_parent(stop.parent_died)
    node = None
    status = EXIT_OK
    try:
        node = factory(stop)
        node.guard_parameters()
        node.run()
    except ParameterError as exc:
        print(f"{program}: invalid parameter: {exc}", file=sys.stderr, flush=True)
        status = EXIT_PARAMETER
    except GraphError as exc:
        print(f"{program}: error: {exc}", file=sys.stderr, flush=True)
        status = EXIT_ERROR
    except (Interrupted, KeyboardInterrupt):
        print(f"{program}: stopped by signal", file=sys.stderr, flush=True)
    except Exception:                                   # a bug: say where, exit 1
        traceback.print_exc()
        status = EXIT_ERROR
    finally:
        if node is not None:
            try:
                node.close()
            except Exception:
                traceback.print_exc()
                status = status or EXIT_ERROR
        guard_exit(status)                              # files closed: a hung teardown ends with `status`
        # A constructor that raised (a ParameterError) leaves a half-built node, kept alive by the
        # cycle with its executor: destroy it now, while the context is up, not whenever the
        # garbage collector reaches it after rclpy's shutdown (a start-up error once ended in a
        # segfault, status -11, after its message had been printed).
        built = node if node is not None else stop.node
        if built is not None:
            try:
                built.destroy_node()
            except Exception:
                pass
        del built, node
        stop.node = None
        gc.collect()
        rclpy.try_shutdown()
    release_orphan_watchdog()                           # ended on its own (node_main skips atexit)
    return status


__all__ = ["EXIT_ERROR", "EXIT_OK", "EXIT_PARAMETER", "GraphError", "GraphNode", "Interrupted", "WaitTimeout",
           "StopFlag", "node_main", "run_node"]
