"""Reads record_proc's recordings with readers that share no code with it: the `mcap` Python
package, a protobuf decoder of the four CompressedImage fields written here, Pillow for the PNG.

  check_recording.py closed FILE     a cleanly closed recording: every channel has its schema;
                                     per-topic counts equal the recorder's counts (its
                                     record_stats metadata); the arm state's sequence numbers
                                     account for every counted drop; log times never go back
                                     on a channel; every image decodes to 640x480 RGB.
  check_recording.py killed FILE     a recording whose recorder was SIGKILLed: no footer, and
                                     it reads up to its last complete chunk (images decode).
  check_recording.py live BIN_DIR    starts camera_proc (test pattern) and record_proc with its
                                     live view on a free port, connects over the Foxglove
                                     WebSocket protocol, subscribes to /camera/image and
                                     decodes one frame.

Exits non-zero, saying why, when a check fails.
"""

import asyncio
import io
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Chunk, Footer, Message, Schema
from PIL import Image

IMAGE_TOPICS = ["/camera/image", "/camera/perceived"]
# Topic -> the recorder's stream count that says how many it wrote there.
COUNTED = {
    "/camera/image": ("frames", "written"),
    "/perception/answers": ("perception_answers", "written"),
    "/perception/annotations": ("perception_answers", "written"),
    "/arm/commands": ("arm_commands", "written"),
    "/planner/decisions": ("arm_commands", "written"),
    "/arm/state": ("arm_state", "written"),
    "/tf": ("arm_state", "written"),
    "/world/cable": ("world_cable", "written"),
}


def fail(why):
    print(f"[check_recording] FAILED: {why}", file=sys.stderr)
    sys.exit(1)


def varint(buf, i):
    value, shift = 0, 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            return value, i
        shift += 7


def compressed_image(buf):
    """foxglove.CompressedImage: timestamp = 1, data = 2, format = 3, frame_id = 4."""
    fields, i = {}, 0
    while i < len(buf):
        key, i = varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 2:
            n, i = varint(buf, i)
            fields[number] = bytes(buf[i : i + n])
            i += n
        elif wire == 0:
            _, i = varint(buf, i)
        else:
            fail(f"CompressedImage: wire type {wire} of field {number}")
    return fields.get(2, b""), fields.get(3, b"").decode()


def decode_image(payload, where):
    data, fmt = compressed_image(payload)
    if fmt != "png":
        fail(f"{where}: format {fmt!r}, expected png")
    image = Image.open(io.BytesIO(data))
    image.load()
    if image.size != (640, 480) or image.mode != "RGB":
        fail(f"{where}: {image.size} {image.mode}, expected (640, 480) RGB")


def check_closed(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            fail(f"{path}: no summary (not closed cleanly)")
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            if schema is None or not schema.name or not schema.data:
                fail(f"{path}: channel {ch.topic} has no schema")
        stats = None
        for meta in reader.iter_metadata():
            if meta.name == "record_stats":
                stats = json.loads(meta.metadata["counts"])
        if stats is None:
            fail(f"{path}: no record_stats metadata")
        counts = defaultdict(int)
        last_time = {}
        state_seqs = []
        images = 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            topic = channel.topic
            counts[topic] += 1
            if message.log_time < last_time.get(topic, 0):
                fail(f"{path}: {topic}: log time goes back at message {counts[topic]}")
            last_time[topic] = message.log_time
            if topic in IMAGE_TOPICS:
                decode_image(message.data, f"{topic} #{counts[topic]}")
                images += 1
            if topic == "/arm/state":
                state_seqs.append(json.loads(message.data)["seq"])
    streams = stats["streams"]
    for topic, (stream, field) in COUNTED.items():
        want = streams[stream][field]
        if counts[topic] != want:
            fail(f"{path}: {topic}: {counts[topic]} messages, the recorder wrote {want}")
    if counts["/camera/perceived"] != stats["perceived_written"]:
        fail(f"{path}: /camera/perceived: {counts['/camera/perceived']} != {stats['perceived_written']}")
    for name, s in streams.items():
        if s["received"] != s["written"] + s["thinned"]:
            fail(f"{path}: {name}: received {s['received']} != written + thinned")
        if s["first_seq"] is not None and s["publisher_restarts"] == 0:
            span = s["last_seq"] - s["first_seq"] + 1
            if s["received"] + s["dropped"] != span:
                fail(f"{path}: {name}: received + dropped != the publisher's {span}")
    gaps = sum(b - a - 1 for a, b in zip(state_seqs, state_seqs[1:]) if b > a)
    if gaps != streams["arm_state"]["dropped"]:
        fail(f"{path}: arm state: {gaps} missing sequence numbers, {streams['arm_state']['dropped']} counted")
    # The streams that flow all the time. Not the decisions nor the answered frames: a restarted
    # recorder's file may begin after the episode's last command.
    for needed in ["/camera/image", "/arm/state", "/tf"]:
        if counts[needed] == 0:
            fail(f"{path}: nothing on {needed}")
    print(
        f"[check_recording] {Path(path).name}: {sum(counts.values())} messages on "
        f"{len(counts)} channels, each with its schema; {images} images decode; counts match "
        f"the recorder's; dropped: "
        + ", ".join(f"{k} {v['dropped']}" for k, v in streams.items())
    )
    return stats


def check_killed(path):
    messages, images, error = 0, 0, None
    channels, footer = {}, False
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    messages += 1
                    if channels.get(record.channel_id) in IMAGE_TOPICS:
                        decode_image(record.data, f"message {messages}")
                        images += 1
                elif isinstance(record, Footer):
                    footer = True
        except Exception as e:  # the cut chunk: what came before it stands
            error = e
    if footer:
        fail(f"{path}: has a footer: the recorder was not killed before closing")
    if messages == 0 or images == 0:
        fail(f"{path}: nothing readable before the cut ({error})")
    print(
        f"[check_recording] {Path(path).name} (recorder killed): {messages} messages, "
        f"{images} images decode, up to its last complete chunk ({type(error).__name__ if error else 'no partial chunk'})"
    )


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def first_frame(port, deadline_s):
    import websockets

    end = time.monotonic() + deadline_s
    while True:
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None
            )
            break
        except OSError:
            if time.monotonic() > end:
                fail(f"live: nothing listens on port {port}")
            await asyncio.sleep(0.2)
    async with ws:
        subscribed = None
        while time.monotonic() < end:
            msg = await asyncio.wait_for(ws.recv(), timeout=max(0.1, end - time.monotonic()))
            if isinstance(msg, str):
                op = json.loads(msg)
                if op.get("op") == "advertise" and subscribed is None:
                    for ch in op["channels"]:
                        if ch["topic"] == "/camera/image":
                            if ch["schemaName"] != "foxglove.CompressedImage":
                                fail(f"live: /camera/image schema {ch['schemaName']}")
                            subscribed = 7
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": ch["id"]}]}))
            elif msg[0] == 0x01:
                sub, log_time = struct.unpack_from("<IQ", msg, 1)
                if sub == subscribed:
                    decode_image(msg[13:], "live /camera/image")
                    return log_time
        fail("live: no frame within the deadline" if subscribed else "live: /camera/image never advertised")


def test_config(namespace, port):
    """The shipped configuration with a test namespace, the test pattern camera and the live
    view on `port`."""
    text = (Path(__file__).resolve().parent.parent / "config" / "stack.toml").read_text()
    swaps = [
        ('namespace = "untangle"', f'namespace = "{namespace}"'),
        ('backend = "sim"  ', 'backend = "pattern"  '),
        ("live = false", "live = true"),
        ('live_address = "127.0.0.1:8765"', f'live_address = "127.0.0.1:{port}"'),
    ]
    for old, new in swaps:
        if old not in text:
            fail(f"config/stack.toml has no {old!r} to change")
        text = text.replace(old, new, 1)
    return text


def remove_namespace_files(namespace):
    """What iceoryx2 keeps of a namespace by design once its last process ended (the global
    management segment; bus::ipc::remove_namespace does the same for the Rust tests)."""
    for root in ["/dev/shm", "/tmp/iceoryx2"]:
        for path in Path(root).rglob(f"{namespace}_*"):
            if path.is_file():
                path.unlink()


def check_live(bin_dir):
    port = free_port()
    namespace = f"t_live_{os.getpid()}"
    with tempfile.TemporaryDirectory() as tmp:
        config = Path(tmp) / "stack.toml"
        config.write_text(test_config(namespace, port))
        env = dict(os.environ, UNTANGLE_CONFIG=str(config), UNTANGLE_RECORDING=str(Path(tmp) / "live.mcap"))
        procs = [subprocess.Popen([str(Path(bin_dir) / b)], env=env) for b in ["record_proc", "camera_proc"]]
        try:
            log_time = asyncio.run(first_frame(port, 30.0))
        finally:
            for p in reversed(procs):
                p.send_signal(signal.SIGTERM)
            for p in procs:
                p.wait(timeout=10)
            remove_namespace_files(namespace)
    print(f"[check_recording] live view on port {port}: subscribed to /camera/image, one frame decoded (log time {log_time})")


def main():
    if len(sys.argv) != 3 or sys.argv[1] not in ("closed", "killed", "live"):
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    what, arg = sys.argv[1:]
    {"closed": check_closed, "killed": check_killed, "live": check_live}[what](arg)


if __name__ == "__main__":
    main()
