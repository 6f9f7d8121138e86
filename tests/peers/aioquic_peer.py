#!/usr/bin/env python3
"""An independent hostile QUIC peer for the game server, built on aioquic (a QUIC stack that
shares no code with ours). It speaks the wire format itself -- 4-byte little-endian length
prefixed postcard frames on the control stream, postcard datagrams (protocol/PROTOCOL.md) --
hand-encoding the few messages it needs, and plays these scenarios against a running server:

  wrong_alpn     handshake offering "h3" instead of "deferred-engine": must fail
  join           Hello on the control stream, Welcome back (pinned certificate fingerprint)
  oversized      datagrams over the 512-byte limit (dropped), then a stream frame declaring
                 5000 bytes (connection closed with ProtocolViolation, code 6)
  sequence       duplicated, replayed, gap-jumping and far-future input sequence numbers
  stream_flood   more bidirectional and unidirectional streams than the server grants
                 (aioquic's own limit checks overridden): the server must close the connection

Prints one JSON object with the outcome of each scenario on stdout; the Rust test
(tests/tests/hostile_aioquic.rs) checks it against the server's counters.

Usage: aioquic_peer.py --host 127.0.0.1 --port PORT --fingerprint HEX --protocol-version N
       [--pause]
"""

import argparse
import asyncio
import hashlib
import json
import ssl
import struct
import sys

from aioquic.asyncio import connect
from aioquic.asyncio.protocol import QuicConnectionProtocol
from aioquic.quic.configuration import QuicConfiguration
from aioquic.quic.events import (
    ConnectionTerminated,
    DatagramFrameReceived,
    StreamDataReceived,
)
from cryptography.hazmat.primitives.serialization import Encoding

ALPN = "deferred-engine"
TIMEOUT = 5.0
# The protocol version to claim in Hello (--protocol-version).
VERSION = [0]


# --- postcard, by hand ------------------------------------------------------------------------


def varint(n: int) -> bytes:
    """postcard's unsigned LEB128 varint."""
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def frame(payload: bytes) -> bytes:
    return struct.pack("<I", len(payload)) + payload


def hello(name: str, version: int) -> bytes:
    """ClientMsg::Hello { version: u32, name: String } is variant 0."""
    raw = name.encode()
    return frame(varint(0) + varint(version) + varint(len(raw)) + raw)


def move(forward: float, strafe: float = 0.0, run: bool = False) -> bytes:
    """ClientCommand::Move { forward: f32, strafe: f32, run: bool } is variant 0."""
    return varint(0) + struct.pack("<ff", forward, strafe) + bytes([1 if run else 0])


def input_datagram(seq: int, frames: list, render_tick: int = 0) -> bytes:
    """ClientDatagram::Input(InputPacket { seq: u32, frames: Vec<InputFrame> }), variant 0;
    each InputFrame is { commands: Vec<ClientCommand>, render_tick: u32, render_frac: u8 }
    (protocol 4)."""
    out = varint(0) + varint(seq & 0xFFFFFFFF) + varint(len(frames))
    for commands in frames:
        out += varint(len(commands)) + b"".join(commands)
        out += varint(render_tick & 0xFFFFFFFF) + bytes([0])
    return out


# --- the peer ---------------------------------------------------------------------------------


class Peer(QuicConnectionProtocol):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.stream = bytearray()
        self.got_stream = asyncio.Event()
        self.datagrams = 0
        self.terminated = None
        self.got_terminated = asyncio.Event()

    def quic_event_received(self, event):
        if isinstance(event, StreamDataReceived):
            self.stream += event.data
            self.got_stream.set()
        elif isinstance(event, DatagramFrameReceived):
            self.datagrams += 1
        elif isinstance(event, ConnectionTerminated):
            self.terminated = {
                "error_code": event.error_code,
                "frame_type": event.frame_type,
                "reason": event.reason_phrase,
            }
            self.got_terminated.set()

    def fingerprint(self) -> str:
        cert = self._quic.tls._peer_certificate
        return hashlib.sha256(cert.public_bytes(Encoding.DER)).hexdigest()

    async def first_frame(self) -> bytes:
        """The payload of the first complete server frame on the control stream."""
        while True:
            if len(self.stream) >= 4:
                n = struct.unpack("<I", self.stream[:4])[0]
                if len(self.stream) >= 4 + n:
                    return bytes(self.stream[4 : 4 + n])
            self.got_stream.clear()
            await asyncio.wait_for(self.got_stream.wait(), TIMEOUT)

    async def wait_terminated(self, timeout: float = TIMEOUT):
        try:
            await asyncio.wait_for(self.got_terminated.wait(), timeout)
        except asyncio.TimeoutError:
            return None
        return self.terminated


def configuration(alpn: str) -> QuicConfiguration:
    c = QuicConfiguration(
        is_client=True,
        alpn_protocols=[alpn],
        max_datagram_frame_size=65536,
        idle_timeout=10.0,
        server_name="localhost",
    )
    # Certificate pinning, not a CA: the fingerprint is checked after the handshake.
    c.verify_mode = ssl.CERT_NONE
    return c


class Session:
    """One connection: `async with Session(args, alpn) as peer`."""

    def __init__(self, args, alpn: str = ALPN):
        self.ctx = connect(
            args.host,
            args.port,
            configuration=configuration(alpn),
            create_protocol=Peer,
        )
        self.args = args

    async def __aenter__(self) -> Peer:
        peer = await asyncio.wait_for(self.ctx.__aenter__(), TIMEOUT)
        if peer.fingerprint() != self.args.fingerprint:
            raise RuntimeError(f"server certificate {peer.fingerprint()} is not the pinned one")
        return peer

    async def __aexit__(self, *exc):
        try:
            await asyncio.wait_for(self.ctx.__aexit__(None, None, None), TIMEOUT)
        except Exception:
            pass
        return False


async def join(peer: Peer, name: str) -> int:
    """Sends Hello, returns the stream id once the Welcome (ServerMsg variant 0) is in."""
    sid = peer._quic.get_next_available_stream_id()
    peer._quic.send_stream_data(sid, hello(name, VERSION[0]))
    peer.transmit()
    payload = await peer.first_frame()
    if not payload or payload[0] != 0:
        raise RuntimeError(f"expected a Welcome, got variant {payload[:1].hex()}")
    return sid


# --- scenarios --------------------------------------------------------------------------------


async def wrong_alpn(args) -> dict:
    try:
        async with Session(args, alpn="h3"):
            return {"refused": False}
    except Exception as e:  # ConnectionError from aioquic, or a timeout
        return {"refused": True, "error": f"{type(e).__name__}: {e}"}


async def oversized(args) -> dict:
    async with Session(args) as peer:
        await join(peer, "aioquic-big")
        for size in (513, 700, 1000):
            for _ in range(10):
                peer._quic.send_datagram_frame(bytes(size))
        peer.transmit()
        await asyncio.sleep(0.5)
        still_open = peer.terminated is None
    async with Session(args) as peer:
        sid = peer._quic.get_next_available_stream_id()
        # Variant byte 1 (Bye), so the version peek does not answer first.
        peer._quic.send_stream_data(sid, struct.pack("<I", 5000) + b"\x01" * 64)
        peer.transmit()
        closed = await peer.wait_terminated()
    return {"datagrams_sent": 30, "open_after_datagrams": still_open, "frame_close": closed}


async def sequence(args) -> dict:
    step = [move(1.0)]
    sends = [
        (10, [step]),
        (10, [step]),
        (10, [step]),
        (12, [step, step, step]),
        (1000, [step]),
        (12, [step]),
        (11, [step]),
        (1000 + (1 << 31) + 5, [step]),
        (1000, [step]),
    ]
    async with Session(args) as peer:
        await join(peer, "aioquic-seq")
        for seq, frames in sends:
            peer._quic.send_datagram_frame(input_datagram(seq, frames))
            peer.transmit()
            await asyncio.sleep(0.005)
        await asyncio.sleep(0.5)
        if args.pause:
            # Let the caller read the server's counters for this connection while it is open.
            print(json.dumps({"checkpoint": "sequence"}), flush=True)
            await asyncio.get_running_loop().run_in_executor(None, sys.stdin.readline)
        return {"sent": len(sends), "open": peer.terminated is None}


async def stream_flood(args) -> dict:
    async with Session(args) as peer:
        await join(peer, "aioquic-streams")
        quic = peer._quic
        # Pretend the server granted far more streams than it did.
        quic._remote_max_streams_bidi = 1000
        quic._remote_max_streams_uni = 1000
        opened = 0
        for uni in [False] * 20 + [True] * 5:
            sid = quic.get_next_available_stream_id(is_unidirectional=uni)
            quic.send_stream_data(sid, hello("flood", VERSION[0]))
            opened += 1
        peer.transmit()
        closed = await peer.wait_terminated()
        return {"opened": opened, "close": closed}


async def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--fingerprint", required=True, help="SHA-256 of the server certificate (hex)")
    p.add_argument(
        "--pause",
        action="store_true",
        help='after the sequence abuse print {"checkpoint": "sequence"} and wait for a line on stdin',
    )
    p.add_argument("--protocol-version", type=int, required=True, help="PROTOCOL_VERSION")
    args = p.parse_args()
    VERSION[0] = args.protocol_version
    args.fingerprint = args.fingerprint.replace(":", "").lower()
    result = {}
    for name, scenario in [
        ("wrong_alpn", wrong_alpn),
        ("oversized", oversized),
        ("sequence", sequence),
        ("stream_flood", stream_flood),
    ]:
        try:
            result[name] = await scenario(args)
        except Exception as e:
            result[name] = {"error": f"{type(e).__name__}: {e}"}
    json.dump(result, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(asyncio.run(main()))
