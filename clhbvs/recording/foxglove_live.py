"""Foxglove live: the run's log served over Foxglove's WebSocket protocol (foxglove-sdk) while it
runs, on ws://127.0.0.1:PORT.

Every channel of log.mcap is announced with its own schema and gets the log's own bytes once a
flush (McapLog's tee), the /plots channels included (``live_plots``); ``/robot`` carries the
Panda's meshes once, a foxglove.SceneUpdate whose entities ride on the /tf link frames. The
server lives in the process that made it, with a context of its own (no global state), and
serves until ``stop``; a finished run is served again by ``replay`` (``clhbvs view
--foxglove``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from clhbvs.recording import topics

DEFAULT_PORT = 8765  # Foxglove's own default: one SSH tunnel (-L 8765:127.0.0.1:8765) always works
ROBOT_TOPIC = topics.ROBOT
# sent once: a client that subscribes later is given the last one again
LATCHED = (ROBOT_TOPIC, topics.CAMERA_CALIBRATION)
RESEND_AFTER_S = 0.5  # a latched topic's second send after a subscription


class FoxgloveTaken(RuntimeError):
    """The port is in use."""


class FoxgloveServer:
    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1"):
        import foxglove

        self._fg = foxglove
        self.context = foxglove.Context()
        self._channels: dict[str, object] = {}
        self._latched: dict[str, tuple[int, bytes]] = {}
        self.subscribed = threading.Event()  # set at a client's first subscription
        try:
            self.server = foxglove.start_server(
                name="clhbvs",
                host=host,
                port=port,
                context=self.context,
                server_listener=_Latch(self),  # type: ignore[arg-type]  # the hook it uses
            )
        except RuntimeError as exc:
            raise FoxgloveTaken(f"ws://{host}:{port}: {exc}") from None
        self.host, self.port = host, self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def tunnel_hint(self) -> str:
        return f"ssh -L {self.port}:127.0.0.1:{self.port} <this machine>, then open {self.url}"

    def announce(self, channels) -> None:
        """Channels as McapLog.channels() gives them: (topic, message encoding, schema name,
        schema encoding, schema data, metadata)."""
        fg = self._fg
        for topic, encoding, name, schema_encoding, data, metadata in channels:
            if topic in self._channels:
                continue
            schema = fg.Schema(name=name, encoding=schema_encoding, data=data)
            self._channels[topic] = fg.Channel(
                topic,
                schema=schema,
                message_encoding=encoding,
                context=self.context,
                metadata={str(k): str(v) for k, v in metadata.items()},
            )

    def publish(self, messages) -> None:
        """(topic, log time ns, bytes) — the log's messages, as they were written."""
        channels = self._channels
        for topic, ns, data in messages:
            channel = channels.get(topic)
            if channel is not None:
                channel.log(data, log_time=ns)  # type: ignore[attr-defined]
                if topic in LATCHED:
                    self._latched[topic] = (ns, data)

    def resend(self, topic: str) -> None:
        """The last message of a LATCHED topic again (a client has just subscribed to it)."""
        last = self._latched.get(topic)
        channel = self._channels.get(topic)
        if last is not None and channel is not None:
            channel.log(last[1], log_time=last[0])  # type: ignore[attr-defined]

    def robot(self, link_frames: dict[str, str]) -> None:
        """The Panda's meshes, once: a SceneUpdate of one entity per link, each on its /tf
        frame (``link_frames``: URDF link → frame, the base link on "base")."""
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        name = SceneUpdate.DESCRIPTOR.full_name
        self.announce([(ROBOT_TOPIC, "protobuf", name, "protobuf", _descriptor(SceneUpdate), {})])
        self.publish([(ROBOT_TOPIC, 0, robot_scene(link_frames).SerializeToString())])

    def stop(self) -> None:
        self.server.stop()


class _Latch:
    """The server's listener: a subscription to a LATCHED topic gets its last message."""

    def __init__(self, server: FoxgloveServer):
        self.server = server

    def on_subscribe(self, client, channel) -> None:
        self.server.subscribed.set()
        if channel.topic in LATCHED:
            self.server.resend(channel.topic)
            # and once more shortly after: the callback may run before the subscription takes
            # effect (on a loaded machine the first resend then reached nobody: no /robot)
            later = threading.Timer(RESEND_AFTER_S, self.server.resend, (channel.topic,))
            later.daemon = True
            later.start()


def _descriptor(cls) -> bytes:
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    files, todo = {}, [cls.DESCRIPTOR.file]
    while todo:
        f = todo.pop()
        if f.name not in files:
            files[f.name] = f
            todo += list(f.dependencies)
    fds = FileDescriptorSet()
    for f in files.values():
        f.CopyToProto(fds.file.add())
    return fds.SerializeToString()


def robot_scene(link_frames: dict[str, str]):
    """A foxglove.SceneUpdate with the Panda's collision meshes (OBJ, grey), an entity a link,
    each at its visual origin in its link's frame, kept until replaced."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    from clhbvs.frames import matrix_to_quat_xyzw
    from clhbvs.recording.robot_meshes import robot_visuals

    update = SceneUpdate()
    for link, mesh, T in robot_visuals():
        frame = link_frames.get(link)
        if frame is None:
            continue
        collision = Path(mesh).parent.parent / "collision" / Path(mesh).name
        path = collision if collision.is_file() else Path(mesh)
        entity = update.entities.add(id=link, frame_id=frame, frame_locked=True)
        model = entity.models.add(media_type="model/obj", data=path.read_bytes())
        model.override_color = True
        model.color.r = model.color.g = model.color.b = 0.85
        model.color.a = 1.0
        model.scale.x = model.scale.y = model.scale.z = 1.0
        model.pose.position.x, model.pose.position.y, model.pose.position.z = T[:3, 3]
        q = matrix_to_quat_xyzw(T[:3, :3])
        o = model.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in q)
    return update


class FoxgloveLive:
    """The run's side: a Sink that hands the log's messages to the server (McapLog's tee), the
    channels announced from the log before the first tick."""

    def __init__(self, server: FoxgloveServer):
        self.server = server

    def start(self, log) -> None:
        self.server.announce(log.channels())
        self.server.robot(LINK_FRAMES)

    def take(self, messages) -> None:
        self.server.publish(messages)

    # a Sink: the log's messages come through take; the server outlives the run
    def write(self, record) -> None:
        pass

    def end_tick(self, t: float) -> None:
        pass

    def close(self) -> None:
        pass


LINK_FRAMES = {"panda_link0": "base", **{f"panda_link{i}": f"panda_link{i}" for i in range(1, 9)}}
LINK_FRAMES.update({n: n for n in ("panda_hand", "panda_leftfinger", "panda_rightfinger")})


def replay(
    server: FoxgloveServer, log_path: Path, speed: float = 1.0, stop=None, waiting=None
) -> int:
    """Publish a finished run's log.mcap at ``speed`` × its simulated time (0: as fast as it
    reads), from when a client has subscribed (``waiting()`` is called first if none has);
    returns the messages sent. ``stop()`` true ends it early."""
    from mcap.reader import make_reader

    with open(log_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is not None:
            server.announce(
                (
                    c.topic,
                    c.message_encoding,
                    summary.schemas[c.schema_id].name,
                    summary.schemas[c.schema_id].encoding,
                    summary.schemas[c.schema_id].data,
                    dict(c.metadata),
                )
                for c in summary.channels.values()
            )
        server.robot(LINK_FRAMES)
        if not server.subscribed.is_set() and waiting is not None:
            waiting()
        server.subscribed.wait()
        time.sleep(0.5)  # the client's other subscriptions of the same request
        t0, n = time.monotonic(), 0
        for _, channel, message in reader.iter_messages(log_time_order=True):
            if stop is not None and stop():
                break
            if speed > 0:
                lag = message.log_time * 1e-9 / speed - (time.monotonic() - t0)
                if lag > 0:
                    time.sleep(lag)
            server.publish([(channel.topic, message.log_time, message.data)])
            n += 1
    return n
