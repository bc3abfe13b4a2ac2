"""Protocol: round trips for every command, decoder rejection rules, and corruption fuzzing."""

import struct
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from softwrist_rig import protocol as P

# One well-formed example per command (payload built by the public helpers where they exist).
EXAMPLES = {
    P.Command.HELLO: P.hello(1),
    P.Command.SET_TARGETS: P.set_targets(2, [1, -2, 2**31 - 1, -(2**31)]),
    P.Command.STOP: P.stop(3),
    P.Command.STATUS: P.status_request(4),
    P.Command.HEARTBEAT: P.heartbeat(5),
    P.Command.REARM: P.rearm(10),
    P.Command.SET_LIMITS: P.set_limits(11, [-100, -200, 0, -6400], [1400, 0, 5, 6400]),
    P.Command.ZERO: P.zero(12),
    P.Command.HELLO_REPLY: P.HelloInfo(1, (0, 1, 0), "UNO3", 3000, 60000).to_frame(6),
    P.Command.STATUS_REPLY: P.Status(
        (10, -20, 0, 60000),
        P.StatusFlag.MOVING | P.StatusFlag.READY,
        P.FaultCode.NONE,
        0xFF,
        7,
        123456,
    ).to_frame(7),
    P.Command.ACK: P.ack(8, P.Command.STOP),
    P.Command.NAK: P.nak(9, P.Command.SET_TARGETS, P.NakCode.SOFT_LIMIT, 2),
}


def test_examples_cover_every_command():
    assert set(EXAMPLES) == set(P.Command)


def test_limits_payload_round_trip():
    lo, hi = P.parse_limits(EXAMPLES[P.Command.SET_LIMITS])
    assert lo == (-100, -200, 0, -6400) and hi == (1400, 0, 5, 6400)


def test_crc_check_value():
    # CRC-32/ISO-HDLC catalogue check value.
    assert P.crc32(b"123456789") == 0xCBF43926


@pytest.mark.parametrize("command", list(P.Command), ids=lambda c: c.name)
def test_round_trip_every_command(command):
    frame = EXAMPLES[command]
    wire = P.encode(frame)
    assert wire[-1] == 0 and 0 not in wire[:-1]
    dec = P.Decoder()
    assert dec.feed(wire) == [frame]
    assert dec.stats.bad_frames == 0


def test_payload_helpers_round_trip():
    assert P.parse_targets(EXAMPLES[P.Command.SET_TARGETS]) == (1, -2, 2**31 - 1, -(2**31))
    info = P.HelloInfo.from_frame(EXAMPLES[P.Command.HELLO_REPLY])
    assert info == P.HelloInfo(1, (0, 1, 0), "UNO3", 3000, 60000)
    st_ = P.Status.from_frame(EXAMPLES[P.Command.STATUS_REPLY])
    assert st_.positions == (10, -20, 0, 60000) and st_.moving and not st_.watchdog_tripped
    assert st_.bad_frames == 7 and st_.uptime_ms == 123456
    nak = P.Nak.from_frame(EXAMPLES[P.Command.NAK])
    assert nak.code == P.NakCode.SOFT_LIMIT and nak.detail == 2
    assert "SET_TARGETS" in nak.describe() and "SOFT_LIMIT" in nak.describe()


def test_raw_layout_matches_spec():
    raw = P.encode_raw(P.set_targets(0x2A, [1, 2, 3, 4]))
    assert raw[:4] == bytes((P.PROTOCOL_VERSION, 0x2A, 0x02, 16))
    assert raw[4:20] == struct.pack("<4i", 1, 2, 3, 4)
    assert raw[20:] == struct.pack("<I", P.crc32(raw[:20]))


def test_frame_constructor_rejects_bad_fields():
    with pytest.raises(ValueError, match="unknown command"):
        P.Frame(0x42)
    with pytest.raises(ValueError, match="payload must be 16 bytes"):
        P.Frame(P.Command.SET_TARGETS, b"\x00" * 3)
    with pytest.raises(ValueError, match="sequence number"):
        P.Frame(P.Command.STOP, b"", 256)
    with pytest.raises(ValueError, match="int32"):
        P.set_targets(0, [2**31, 0, 0, 0])
    with pytest.raises(ValueError, match="4 values"):
        P.set_targets(0, [0, 0, 0])


@given(st.binary(max_size=600))
def test_cobs_round_trip(data):
    enc = P.cobs_encode(data)
    assert 0 not in enc
    assert P.cobs_decode(enc) == data


def _raw_to_wire(raw_body: bytes) -> bytes:
    """Wire bytes for an arbitrary header+payload with a *correct* CRC."""
    return P.cobs_encode(raw_body + struct.pack("<I", P.crc32(raw_body))) + b"\x00"


def test_decoder_rejection_reasons():
    dec = P.Decoder()
    good = P.encode(P.stop(1))
    # CRC mismatch
    raw = bytearray(P.encode_raw(P.stop(1)))
    raw[-1] ^= 0x01
    assert dec.feed(P.cobs_encode(bytes(raw)) + b"\x00") == []
    assert dec.stats.bad_crc == 1
    # foreign version with a valid CRC: rejected, but remembered
    assert dec.feed(_raw_to_wire(bytes((7, 1, P.Command.STOP, 0)))) == []
    assert dec.stats.bad_version == 1 and dec.foreign_version == 7
    # unknown command
    assert dec.feed(_raw_to_wire(bytes((P.PROTOCOL_VERSION, 1, 0x42, 0)))) == []
    assert dec.stats.unknown_command == 1
    # length field disagrees with the payload, and payload wrong for the command
    assert dec.feed(_raw_to_wire(bytes((P.PROTOCOL_VERSION, 1, P.Command.STOP, 1)))) == []
    assert dec.feed(_raw_to_wire(bytes((P.PROTOCOL_VERSION, 1, P.Command.STOP, 1, 9)))) == []
    assert dec.stats.bad_length == 2
    # too short to hold header + CRC
    assert dec.feed(P.cobs_encode(b"\x01\x02") + b"\x00") == []
    assert dec.stats.bad_length == 3
    # longer than any legal frame: dropped until the next delimiter, then back in sync
    assert dec.feed(b"\x55" * 500 + b"\x00" + good) == [P.stop(1)]
    assert dec.stats.too_long == 1
    # idle delimiters are not errors
    before = dec.stats.bad_frames
    assert dec.feed(b"\x00\x00\x00") == []
    assert dec.stats.bad_frames == before


@pytest.mark.parametrize("delimited", [True, False])
def test_decoder_byte_by_byte_and_resync(delimited):
    frames = [EXAMPLES[c] for c in P.Command]
    garbage = b"\x13\x37garbage" + (b"\x00" if delimited else b"")
    stream = garbage + b"".join(P.encode(f) for f in frames)
    dec = P.Decoder()
    out = []
    for b in stream:
        out += dec.feed(bytes((b,)))
    # Undelimited garbage glues onto the first frame and costs exactly that frame (this is why
    # the host sends a lone delimiter before its first request); everything after is intact.
    assert out == (frames if delimited else frames[1:])
    assert dec.stats.bad_frames == 1  # the garbage (or garbage + first frame), counted once


# ---------------------------------------------------------------------------------------------
# Fuzzing: corrupted frames must never be accepted, and nothing may raise.


def _random_frame(rng) -> P.Frame:
    cmd = list(P.Command)[int(rng.integers(len(P.Command)))]
    payload = rng.bytes(P.PAYLOAD_SIZE[cmd])
    return P.Frame(cmd, payload, int(rng.integers(256)))


def _corrupt(rng, wire: bytes, other: bytes) -> tuple[str, bytes]:
    """One corruption of ``wire`` (an encoded frame incl. delimiter); result ends in 0x00."""
    body = wire[:-1]
    kind = int(rng.integers(4))
    if kind == 0:  # 1-3 distinct flipped bits
        n = int(rng.integers(1, 4))
        bits = rng.choice(len(body) * 8, size=n, replace=False)
        out = bytearray(body)
        for b in bits:
            out[b // 8] ^= 1 << (b % 8)
        return "flip", bytes(out) + b"\x00"
    if kind == 1:  # truncation
        return "truncate", body[: int(rng.integers(len(body)))] + b"\x00"
    if kind == 2:  # insertion of 1-4 random bytes anywhere
        pos = int(rng.integers(len(body) + 1))
        ins = rng.bytes(int(rng.integers(1, 5)))
        return "insert", body[:pos] + ins + body[pos:] + b"\x00"
    # a truncated frame whose delimiter was lost, glued onto the next frame
    return "glue", body[: int(rng.integers(1, len(body)))] + other


def _false_accepts(frames, original: P.Frame, original_body: bytes, corrupted: bytes) -> int:
    """Frames accepted although the original encoding did not survive as its own chunk."""
    intact = original_body in corrupted.split(b"\x00")
    return sum(1 for f in frames if not (intact and f == original))


def test_fuzz_1e5_corrupted_frames():
    rng = np.random.default_rng(20240607)
    pool = [P.encode(_random_frame(rng)) for _ in range(512)]
    dec = P.Decoder()
    n_cases = 100_000
    false_accepts = 0
    kinds: dict[str, int] = {}
    t0 = time.perf_counter()
    for i in range(n_cases):
        wire = pool[i % len(pool)]
        other = pool[(i * 7 + 3) % len(pool)]
        kind, bad = _corrupt(rng, wire, other)
        kinds[kind] = kinds.get(kind, 0) + 1
        frames = dec.feed(bad)
        original = P.Decoder().feed(wire)[0]
        false_accepts += _false_accepts(frames, original, wire[:-1], bad)
    elapsed = time.perf_counter() - t0
    assert false_accepts == 0
    assert sum(kinds.values()) == n_cases and min(kinds.values()) > n_cases // 5
    # After all that abuse, the decoder is still in sync.
    assert dec.feed(P.encode(P.stop(1))) == [P.stop(1)]
    assert elapsed < 30.0


frames_st = st.builds(
    lambda cmd, seq, data: P.Frame(cmd, data[: P.PAYLOAD_SIZE[cmd]], seq),
    st.sampled_from(list(P.Command)),
    st.integers(0, 255),
    st.binary(min_size=P.MAX_PAYLOAD, max_size=P.MAX_PAYLOAD),
)
fuzz_settings = settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


@fuzz_settings
@given(st.binary(max_size=300), st.integers(1, 40))
def test_fuzz_random_bytes_never_raise(data, chunk):
    dec = P.Decoder()
    frames = []
    for i in range(0, len(data), chunk):
        frames += dec.feed(data[i : i + chunk])
    assert frames == []  # random bytes pass a CRC-32 with probability 2**-32


@fuzz_settings
@given(frames_st, st.sets(st.integers(0, 8 * 64 - 1), min_size=1, max_size=3))
def test_fuzz_bit_flips_rejected(frame, bits):
    body = bytearray(P.encode(frame)[:-1])
    bits = {b % (8 * len(body)) for b in bits}
    for b in bits:
        body[b // 8] ^= 1 << (b % 8)
    assert P.Decoder().feed(bytes(body) + b"\x00") == []


@fuzz_settings
@given(frames_st, st.data())
def test_fuzz_truncation_rejected(frame, data):
    body = P.encode(frame)[:-1]
    k = data.draw(st.integers(0, len(body) - 1))
    assert P.Decoder().feed(body[:k] + b"\x00") == []


@fuzz_settings
@given(frames_st, st.data(), st.binary(min_size=1, max_size=6))
def test_fuzz_insertion_rejected_or_original(frame, data, ins):
    wire = P.encode(frame)
    body = wire[:-1]
    pos = data.draw(st.integers(0, len(body)))
    bad = body[:pos] + ins + body[pos:] + b"\x00"
    frames = P.Decoder().feed(bad)
    assert _false_accepts(frames, frame, body, bad) == 0


@pytest.mark.slow
def test_fuzz_1e6_corrupted_frames():
    rng = np.random.default_rng(7)
    pool = [P.encode(_random_frame(rng)) for _ in range(1024)]
    dec = P.Decoder()
    false_accepts = 0
    for i in range(1_000_000):
        wire = pool[i % len(pool)]
        _kind, bad = _corrupt(rng, wire, pool[(i * 13 + 5) % len(pool)])
        frames = dec.feed(bad)
        if frames:
            original = P.Decoder().feed(wire)[0]
            false_accepts += _false_accepts(frames, original, wire[:-1], bad)
    assert false_accepts == 0
