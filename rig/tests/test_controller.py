"""softwrist_rig.controller: the softwrist-mlp format (three encodings, refusals) and the numpy
runtime (feature equations, float32 tolerance, plane -> motor mapping)."""

import json
import math

import numpy as np
import pytest

from softwrist_rig.controller import (
    FEATURES,
    MLPController,
    MLPSpec,
    canonical_bytes,
    load_weights,
    plane_to_motor,
    random_spec,
    save_weights,
    spec_hash,
)

# Measured max |u_f32 - u_f64| on the sequences below: ~1e-6 A (rig/WEIGHTS.md); 10x margin.
F32_TOL_A = 1e-5
SUFFIX = {"json": "json", "npz": "npz", "c-header": "h"}


def error_sequence(n, seed, amp=0.02, noise=0.002, dt=0.01):
    """(n, 2) tip-deflection errors in m: a 0.5 Hz sine per plane plus white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    phase = rng.uniform(0, 2 * np.pi, 2)
    return amp * np.sin(2 * np.pi * 0.5 * t[:, None] + phase) + rng.normal(0, noise, (n, 2))


def assert_specs_equal(a, b, tol=1e-12):
    assert a.activations == b.activations and a.features == b.features
    assert a.plane_mapping == b.plane_mapping and a.metadata == b.metadata
    for x, y in zip(
        (*a.weights, *a.biases, a.input_scales), (*b.weights, *b.biases, b.input_scales)
    ):
        assert x.shape == y.shape
        np.testing.assert_allclose(x, y, rtol=0, atol=tol)
    for k in ("output_scale", "dt", "tau_d", "integral_limit", "point_offset"):
        assert abs(getattr(a, k) - getattr(b, k)) <= tol


@pytest.mark.parametrize("fmt", ["json", "npz", "c-header"])
@pytest.mark.parametrize("n_in", [1, 3])
def test_round_trip(tmp_path, fmt, n_in):
    spec = random_spec(
        n_in, seed=n_in, metadata={"run": "unit", "note": "a */ b /* c", "n": [1, 2]}
    )
    path = save_weights(tmp_path / f"w.{SUFFIX[fmt]}", spec)
    back = load_weights(path)
    assert_specs_equal(spec, back)
    # float64 round trip is exact, not merely within 1e-12
    assert canonical_bytes(back) == canonical_bytes(spec)
    assert back.sha256 == spec.sha256
    x = np.random.default_rng(0).normal(size=(50, n_in))
    np.testing.assert_array_equal(back.forward(x), spec.forward(x))
    assert not list(tmp_path.glob(".*tmp"))  # atomic write leaves no temp file


def test_hash_is_defined_by_content():
    a, b = random_spec(seed=1), random_spec(seed=1, metadata={"other": True})
    assert spec_hash(a) == spec_hash(b)  # metadata and the mapping note are not hashed
    w = list(a.weights)
    w[2] = w[2].copy()
    w[2][0, 0] = np.nextafter(w[2][0, 0], 1.0)  # one ulp
    assert spec_hash(a.replace(weights=tuple(w))) != spec_hash(a)
    assert spec_hash(a.replace(dt=0.02)) != spec_hash(a)
    assert spec_hash(a.replace(activations=("tanh", "tanh", "tanh", "identity"))) != spec_hash(a)


def independent_canonical_bytes(spec):
    """rig/WEIGHTS.md's definition, re-implemented from the text (as the JAX side would):
    version 1 for a spec with point_offset 0, version 2 (one entry more) for one > 0."""
    import struct

    def name(n):
        return struct.pack("<I", len(n.encode())) + n.encode()

    def arr(n, a):
        a = np.asarray(a, dtype="<f8")
        dims = b"".join(struct.pack("<I", d) for d in a.shape)
        return name(n) + b"f" + struct.pack("<I", a.ndim) + dims + a.tobytes()

    def text(n, s):
        return name(n) + b"s" + name(s)

    version = 2 if spec.point_offset > 0 else 1
    out = b"softwrist-mlp\x00" + struct.pack("<II", version, len(spec.weights))
    for i, (w, b, act) in enumerate(zip(spec.weights, spec.biases, spec.activations)):
        out += arr(f"layers.{i}.weight", w) + arr(f"layers.{i}.bias", b)
        out += text(f"layers.{i}.activation", act)
    out += arr("output_scale", spec.output_scale) + struct.pack("<I", len(spec.features))
    out += b"".join(text(f"features.{j}", f) for j, f in enumerate(spec.features))
    for k in ("input_scales", "dt", "tau_d", "integral_limit"):
        out += arr(k, getattr(spec, k))
    if version == 2:
        out += arr("point_offset", spec.point_offset)
    return out


TINY = {
    "weights": (np.array([[0.5]]),),
    "biases": (np.array([-0.25]),),
    "activations": ("tanh",),
    "output_scale": 1.5,
    "features": ("error",),
    "input_scales": np.array([0.01]),
    "dt": 0.01,
    "tau_d": 0.02,
    "integral_limit": 0.05,
}


def test_canonical_bytes_match_the_spec_text():
    for spec in (MLPSpec(**TINY), random_spec(1, seed=2), random_spec(3, seed=2)):
        assert canonical_bytes(spec) == independent_canonical_bytes(spec)
    # Pinned so that a change of the encoding cannot go unnoticed (WEIGHTS.md quotes it).
    assert spec_hash(MLPSpec(**TINY)) == TINY_SHA256


TINY_SHA256 = "e914a9dbd5834a4f9d43aa0f9530f5ad1fe026e01b3e0ea5531a5844df47d1bd"
# The same spec with point_offset 0.09 (format version 2); WEIGHTS.md quotes it too.
TINY_POINT_SHA256 = "dae2d69598628669fc97a6f161a3492158c326b51b6a938bfd022754441cdf69"


def test_canonical_bytes_of_a_point_spec_match_the_spec_text():
    """Version 2 (point_offset > 0): uint32 version 2 and entry("point_offset", scalar) after
    integral_limit, checked against the independent re-implementation and pinned."""
    import hashlib

    tiny = MLPSpec(**TINY, point_offset=0.09)
    for spec in (tiny, random_spec(1, seed=2).replace(point_offset=0.5),
                 random_spec(3, seed=2).replace(point_offset=1e-3)):  # fmt: skip
        assert canonical_bytes(spec) == independent_canonical_bytes(spec)
        assert canonical_bytes(spec)[14:18] == (2).to_bytes(4, "little")
    assert hashlib.sha256(independent_canonical_bytes(tiny)).hexdigest() == TINY_POINT_SHA256
    assert spec_hash(tiny) == TINY_POINT_SHA256
    assert spec_hash(tiny) != spec_hash(tiny.replace(point_offset=0.08))


@pytest.mark.parametrize("zero", [None, 0, 0.0, -0.0])
def test_point_offset_zero_writes_version_1_unchanged(zero):
    """A spec whose point offset is 0 (left out, 0 or -0.0) is written exactly as before the
    field existed: the same bytes in every encoding, version 1, no point_offset anywhere."""
    import hashlib

    from softwrist_rig.controller import encode

    spec = MLPSpec(**TINY) if zero is None else MLPSpec(**TINY, point_offset=zero)
    assert spec.point_offset == 0.0 and math.copysign(1.0, spec.point_offset) == 1.0
    assert spec_hash(spec) == TINY_SHA256
    assert canonical_bytes(spec) == independent_canonical_bytes(MLPSpec(**TINY))
    assert canonical_bytes(spec)[14:18] == (1).to_bytes(4, "little")
    doc = json.loads(encode(spec, "json"))
    assert doc["version"] == 1 and "point_offset" not in doc
    header = encode(spec, "c-header")
    assert b"#define SWMLP_FORMAT_VERSION 1\n" in header and b"POINT" not in header
    for fmt in ("json", "npz", "c-header"):
        assert encode(spec, fmt) == encode(MLPSpec(**TINY), fmt)
    # the reference encodings of a larger spec (test_encodings_are_byte_identical_to_the_reference)
    big = random_spec(3, (5, 7, 10), seed=7)
    if zero is not None:
        big = big.replace(point_offset=zero)
    c_hash, json_hash = _GOLDEN[(3, (5, 7, 10), 7)]
    header = encode(big, "c-header")
    assert (
        hashlib.sha256(header[: header.rindex(b"/* softwrist-mlp-file-sha256 ")]).hexdigest()
        == c_hash
    )
    assert hashlib.sha256(encode(big, "json")).hexdigest() == json_hash


@pytest.mark.parametrize(
    "bad,match",
    [
        (-0.01, r"point_offset must be a finite distance in \[0, 0.5\] m, got -0.01"),
        (0.5000001, r"point_offset must be a finite distance .* got 0.5000001"),
        (1.0, "point_offset must be a finite distance"),
        (float("nan"), "point_offset must be a finite distance .* got nan"),
        (float("inf"), "point_offset must be a finite distance .* got inf"),
        ("far", "point_offset must be a number of metres"),
        (None, "point_offset must be a number of metres"),
    ],
)
def test_point_offset_is_validated(bad, match):
    with pytest.raises(ValueError, match=match):
        MLPSpec(**TINY, point_offset=bad)
    assert MLPSpec(**TINY, point_offset=0.5).point_offset == 0.5  # the bound is allowed


@pytest.mark.parametrize("fmt", ["json", "npz", "c-header"])
def test_point_spec_round_trip(tmp_path, fmt):
    """A version-2 spec reads back exactly from every encoding, and each file says version 2."""
    spec = random_spec(3, seed=8, metadata={"point": "a */ b"}).replace(point_offset=0.09)
    path = save_weights(tmp_path / f"w.{SUFFIX[fmt]}", spec)
    back = load_weights(path)
    assert back.point_offset == 0.09
    assert_specs_equal(spec, back, tol=0)
    assert canonical_bytes(back) == canonical_bytes(spec) == independent_canonical_bytes(spec)
    assert back.sha256 == spec.sha256 != spec.replace(point_offset=0.0).sha256
    data = path.read_bytes()
    if fmt == "json":
        doc = json.loads(data)
        assert doc["version"] == 2 and doc["point_offset"] == 0.09
        keys = list(doc)
        assert keys.index("point_offset") == keys.index("integral_limit") + 1
    elif fmt == "npz":
        with np.load(path, allow_pickle=False) as z:
            assert json.loads(z["header"].tobytes())["version"] == 2
            assert z["point_offset"].shape == () and float(z["point_offset"]) == 0.09
    else:
        text = data.decode("ascii")
        assert "#define SWMLP_FORMAT_VERSION 2\n" in text
        assert f"#define SWMLP_POINT_OFFSET {float(np.float32(0.09)):.8e}f /* m */\n" in text


def test_refuse_bad_point_documents(tmp_path, doc):
    """Version 1 has no point_offset field; version 2 needs one, > 0 (0 is written as version
    1, so a version-2 file with 0 is malformed); other values are refused by name."""
    v1 = dict(doc, point_offset=0.09)
    with pytest.raises(ValueError, match=r"version-1 document: unknown field\(s\) point_offset"):
        load_weights(_write_json(tmp_path, v1))
    v2 = dict(doc, version=2)
    with pytest.raises(ValueError, match=r"version-2 document: missing field\(s\) point_offset"):
        load_weights(_write_json(tmp_path, v2))
    for zero in (0, 0.0, -0.0):
        with pytest.raises(ValueError, match="malformed version-2 file: point_offset is 0"):
            load_weights(_write_json(tmp_path, dict(v2, point_offset=zero)))
    for bad, match in ((-0.09, "finite distance"), (0.7, "finite distance"),
                       ("0.09", "number of metres"), (True, "number of metres"),
                       (None, "number of metres")):  # fmt: skip
        with pytest.raises(ValueError, match=f"point_offset must be a {match}"):
            load_weights(_write_json(tmp_path, dict(v2, point_offset=bad)))
    # a valid value whose hash is not the file's: the version and the offset are hashed
    with pytest.raises(ValueError, match="sha256 mismatch"):
        load_weights(_write_json(tmp_path, dict(v2, point_offset=0.09)))


def test_refuse_bad_point_npz(tmp_path):
    spec = random_spec(seed=3).replace(point_offset=0.09)
    path = save_weights(tmp_path / "w.npz", spec)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    head = json.loads(arrays["header"].tobytes())

    def write(arrays, **changes):
        out = dict(arrays)
        h = json.dumps(dict(head, **changes)).encode()
        out["header"] = np.frombuffer(h, np.uint8)
        np.savez(path, **out)
        return path

    missing = {k: v for k, v in arrays.items() if k != "point_offset"}
    with pytest.raises(ValueError, match=r"npz missing array\(s\) point_offset"):
        load_weights(write(missing))
    with pytest.raises(ValueError, match="malformed version-2 file: point_offset is 0"):
        load_weights(write(dict(arrays, point_offset=np.array(0.0))))
    with pytest.raises(ValueError, match="point_offset must be a finite distance"):
        load_weights(write(dict(arrays, point_offset=np.array(-0.09))))
    with pytest.raises(ValueError, match=r"npz has unknown array\(s\) point_offset"):
        load_weights(write(arrays, version=1))
    assert load_weights(write(arrays)).point_offset == 0.09  # the writer above is faithful


def _rehash(body: str) -> str:
    import hashlib

    return body + f"/* softwrist-mlp-file-sha256 {hashlib.sha256(body.encode()).hexdigest()} */\n"


def test_refuse_bad_point_c_header(tmp_path):
    """With the file hash recomputed after the edit, a version-2 header's SWMLP_POINT_OFFSET
    must match its document and be there; a version-1 header must not define it; and the
    encoder refuses an offset that is 0 in float32."""
    p = save_weights(tmp_path / "w.h", random_spec(3, seed=5).replace(point_offset=0.09))
    text = p.read_text()
    body = text[: text.rindex("/* softwrist-mlp-file-sha256 ")]
    define = f"#define SWMLP_POINT_OFFSET {float(np.float32(0.09)):.8e}f /* m */\n"
    assert define in body
    p.write_text(_rehash(body.replace(define, "#define SWMLP_POINT_OFFSET 1.0e-01f /* m */\n")))
    with pytest.raises(ValueError, match="C header SWMLP_POINT_OFFSET is '1.0e-01f'"):
        load_weights(p)
    p.write_text(_rehash(body.replace(define, "")))
    with pytest.raises(ValueError, match="C header lacks #define SWMLP_POINT_OFFSET"):
        load_weights(p)
    p.write_text(_rehash(body))
    assert load_weights(p).point_offset == 0.09

    p1 = save_weights(tmp_path / "w1.h", random_spec(3, seed=5))
    text = p1.read_text()
    body = text[: text.rindex("/* softwrist-mlp-file-sha256 ")]
    anchor = "#define SWMLP_I_MAX 5.00000007e-02f /* m s */\n"
    assert anchor in body
    p1.write_text(_rehash(body.replace(anchor, anchor + define)))
    with pytest.raises(ValueError, match="version 1 .* defines SWMLP_POINT_OFFSET"):
        load_weights(p1)

    with pytest.raises(ValueError, match="point_offset = 1e-300 .* float32"):
        save_weights(tmp_path / "w2.h", random_spec(3, seed=5).replace(point_offset=1e-300))
    assert not (tmp_path / "w2.h").exists()


def _write_json(tmp_path, doc):
    p = tmp_path / "w.json"
    p.write_text(json.dumps(doc))
    return p


@pytest.fixture
def doc():
    spec = random_spec(seed=3)
    from softwrist_rig.controller import encode

    return json.loads(encode(spec, "json"))


def test_refuse_wrong_format(tmp_path, doc):
    doc["format"] = "keras-h5"
    with pytest.raises(ValueError, match="wrong format 'keras-h5'"):
        load_weights(_write_json(tmp_path, doc))


@pytest.mark.parametrize("version", [0, 3, 99, "1", True, None])
def test_refuse_wrong_version(tmp_path, doc, version):
    # Version 2 (a point network) is read since point_offset; the others are still refused.
    doc["version"] = version
    with pytest.raises(ValueError, match=f"unsupported softwrist-mlp version {version!r}"):
        load_weights(_write_json(tmp_path, doc))


def test_refuse_inconsistent_shapes(tmp_path, doc):
    doc["layers"][2]["weight"] = [row[:-1] for row in doc["layers"][2]["weight"]]  # (10, 6)
    with pytest.raises(ValueError, match=r"layer 2: weight shape \(10, 6\).*7 outputs of layer 1"):
        load_weights(_write_json(tmp_path, doc))
    doc2 = json.loads(json.dumps(doc))
    doc2["layers"][2]["weight"] = doc["layers"][2]["weight"]
    doc["layers"][2]["weight"] = [[*row, 0.0] for row in doc["layers"][2]["weight"]]
    doc["layers"][1]["bias"] = doc["layers"][1]["bias"][:-1]
    with pytest.raises(ValueError, match=r"layer 1: bias shape \(6,\)"):
        load_weights(_write_json(tmp_path, doc))


def test_refuse_wrong_input_count(tmp_path, doc):
    doc["features"] = ["error"]
    with pytest.raises(ValueError, match=r"layer 0: weight shape \(5, 3\).*the 1 features"):
        load_weights(_write_json(tmp_path, doc))


def test_refuse_wrong_hash(tmp_path, doc):
    doc["layers"][0]["bias"][0] += 1e-15
    with pytest.raises(ValueError, match="sha256 mismatch"):
        load_weights(_write_json(tmp_path, doc))


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity"])
def test_refuse_non_finite_json(tmp_path, doc, bad):
    text = json.dumps(doc).replace(repr(doc["output_scale"]), bad, 1)
    p = tmp_path / "w.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=f"contains {bad}"):
        load_weights(p)


def test_refuse_non_finite_npz_and_spec(tmp_path):
    spec = random_spec(seed=4)
    with pytest.raises(ValueError, match="layer 1 weight contains NaN"):
        w = list(spec.weights)
        w[1] = w[1].copy()
        w[1][0, 0] = np.nan
        spec.replace(weights=tuple(w))
    path = save_weights(tmp_path / "w.npz", spec)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["layers.3.bias"] = np.array([np.inf])
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match="layer 3 bias contains inf"):
        load_weights(path)


def test_refuse_edited_c_header(tmp_path):
    path = save_weights(tmp_path / "w.h", random_spec(seed=5))
    text = path.read_text()
    head, table = text.split("static SWMLP_CONST float swmlp_w1", 1)
    first = table.index("{") + 1
    number = table[first:].split(",", 1)[0].strip()  # e.g. -5.31343687e-01f
    edited = table[:first] + table[first:].replace(number, "0.125f", 1)
    path.write_text(head + "static SWMLP_CONST float swmlp_w1" + edited)
    with pytest.raises(ValueError, match="file hash mismatch"):
        load_weights(path)


def test_refuse_other_files(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"\x80\x04pickle")
    with pytest.raises(ValueError, match="not a softwrist-mlp file"):
        load_weights(p)
    with pytest.raises(ValueError, match="suffix"):
        save_weights(tmp_path / "w.pkl", random_spec())


def reference_features(spec, errors):
    """Direct transcription of the feature equations (rig/WEIGHTS.md), float64, one plane."""
    a = math.exp(-spec.dt / spec.tau_d)
    i = d = 0.0
    e_prev = None
    out = []
    for e in errors:
        if e_prev is None:
            e_prev = e
        i = min(max(i + e * spec.dt, -spec.integral_limit), spec.integral_limit)
        d = a * d + (1 - a) * (e - e_prev) / spec.dt
        e_prev = e
        raw = {"error": e, "integral": i, "derivative": d}
        out.append([raw[f] / s for f, s in zip(spec.features, spec.input_scales)])
    return np.array(out)


@pytest.mark.parametrize("features", [("error",), FEATURES, ("derivative", "error")])
def test_feature_equations(features):
    base = random_spec(3, seed=6, integral_limit=0.002)  # small I_max so the clip is exercised
    n = len(features)
    spec = MLPSpec(
        weights=(random_spec(n, seed=6).weights[0], *base.weights[1:]),
        biases=base.biases,
        activations=base.activations,
        output_scale=base.output_scale,
        features=features,
        input_scales=np.array(
            [{"error": 0.01, "integral": 0.002, "derivative": 0.1}[f] for f in features]
        ),
        dt=base.dt,
        tau_d=base.tau_d,
        integral_limit=base.integral_limit,
    )
    errors = error_sequence(400, seed=7)
    ctrl = MLPController(spec)
    state = ctrl.init()
    xs, us = [], []
    for e in errors:
        x, _ = ctrl.features(state, e)
        u, state = ctrl.step(state, e)
        xs.append(x)
        us.append(u)
    xs, us = np.array(xs), np.array(us)
    for p in range(2):
        ref = reference_features(spec, errors[:, p])
        np.testing.assert_allclose(xs[:, p, :], ref, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(us[:, p], spec.forward(ref), rtol=1e-13, atol=1e-15)
    if "integral" in features:
        assert np.any(np.abs(xs[:, :, features.index("integral")]) == 1.0)  # clipped at I_max
    if "derivative" in features:
        assert np.all(xs[0, :, features.index("derivative")] == 0.0)  # D_0 = 0
    assert np.all(np.abs(us) < spec.output_scale)


@pytest.mark.parametrize("n_in", [1, 3])
def test_float32_tolerance(n_in):
    worst = 0.0
    for seed in range(3):
        spec = random_spec(n_in, seed=seed)
        c64, c32 = MLPController(spec), MLPController(spec, np.float32)
        s64, s32 = c64.init(), c32.init()
        for e in error_sequence(2000, seed=seed):
            u64, s64 = c64.step(s64, e)
            u32, s32 = c32.step(s32, e)
            assert u32.dtype == np.float32
            worst = max(worst, float(np.max(np.abs(u64 - u32))))
    assert 0 < worst < F32_TOL_A


def test_plane_to_motor():
    # motors (1, 2, 4, 5)
    np.testing.assert_array_equal(plane_to_motor(np.array([0.5, 0.0])), [0.5, 0.5, 0, 0])  # radial
    np.testing.assert_array_equal(plane_to_motor(np.array([-0.5, 0.0])), [0, 0, 0.5, 0.5])  # ulnar
    np.testing.assert_array_equal(
        plane_to_motor(np.array([0.0, 0.3])), [0.3, 0, 0.3, 0]
    )  # extension
    np.testing.assert_array_equal(
        plane_to_motor(np.array([0.0, -0.3])), [0, 0.3, 0, 0.3]
    )  # flexion
    np.testing.assert_array_equal(plane_to_motor(np.array([0.5, -0.3])), [0.5, 0.8, 0.0, 0.3])
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        plane_to_motor(np.zeros(4))


def test_step_checks_shape():
    ctrl = MLPController(random_spec())
    with pytest.raises(ValueError, match=r"error must have shape \(2,\)"):
        ctrl.step(ctrl.init(), np.zeros(3))


# SHA-256 of the encodings written before the C header moved to a template file
# (softwrist_rig/templates/mlp_header.h.in): the move must not change a byte.
_GOLDEN = {
    (1, (5, 7, 10), 0): ("0138eccefab3c19b9adbc173e39fb486412812fb76dca7ba6c976d6f6bd06076",
                         "29ca276344356dae63e177707e6002013ab3e3012180dc315dd762bee935a9cf"),
    (2, (4,), 3): ("0454dea321168c3c2d11d456ae7c1a409ab460c6afc9fb860b47f7b979d3df82",
                   "4558b1fb42422d4d7e8578cbdd26834b3b616d24e586daaee95432941d84be52"),
    (3, (5, 7, 10), 7): ("cec34fa524a0c532fbbc91cd77cbf7f4a6c91ae92466e1a8d28963cf2236b1f8",
                         "dbbd6b838f9befdcf35c2cf70fc729be1c5e47aecd20213b20dfed56baf2b3a5"),
    (3, (), 1): ("db1e2845e1f216115f3ded999fb24af058500d3b46eddc823ae3258bf0e04b18",
                 "c3c307c31557f1cc30b4091ddab77bf312f307492349c8d720492d28f887fc42"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(_GOLDEN), ids=str)
def test_encodings_are_byte_identical_to_the_reference(case):
    import hashlib

    from softwrist_rig.controller import encode

    n_in, hidden, seed = case
    spec = random_spec(n_in, hidden, seed=seed)
    if n_in == 2:
        spec = spec.replace(activations=("tanh", "identity"))
    c_hash, json_hash = _GOLDEN[case]
    # Issue 11 (item 6) appended one line, the whole-file hash; everything before it is as before.
    header = encode(spec, "c-header")
    body, last = header[: header.rindex(b"/* softwrist-mlp-file-sha256 ")], header.splitlines()[-1]
    assert hashlib.sha256(body).hexdigest() == c_hash
    assert last == f"/* softwrist-mlp-file-sha256 {hashlib.sha256(body).hexdigest()} */".encode()
    assert hashlib.sha256(encode(spec, "json")).hexdigest() == json_hash


@pytest.mark.parametrize(
    "edit",
    [
        ("#define SWMLP_OUTPUT_SCALE", "#define SWMLP_OUTPUT_SCALE 2.0f /* A */\n#define X"),
        ("#define SWMLP_I_MAX ", "#define SWMLP_I_MAX 9.9e+00f //"),
        ("#define SWMLP_SCALE_0 ", "#define SWMLP_SCALE_0 1.0f //"),
        ("acc += SWMLP_RD", "acc -= SWMLP_RD"),
        ("Float32 arithmetic", "Float64 arithmetic"),
    ],
)
def test_c_header_hash_covers_the_whole_file(tmp_path, edit):
    """Any edit of a generated header is refused: defines, C code and comments (issue 11)."""
    p = save_weights(tmp_path / "w.h", random_spec(3, seed=5))
    text = p.read_text()
    old, new = edit
    assert old in text
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(ValueError, match="file hash mismatch"):
        load_weights(p)


def test_c_header_defines_are_reparsed(tmp_path):
    """With the file hash recomputed after an edit, the define checks still refuse it."""
    import hashlib

    p = save_weights(tmp_path / "w.h", random_spec(3, seed=5))
    text = p.read_text()
    body = text[: text.rindex("/* softwrist-mlp-file-sha256 ")]
    body = body.replace("#define SWMLP_DT 9.99999978e-03f", "#define SWMLP_DT 0.0f", 1)
    assert "SWMLP_DT 0.0f" in body
    p.write_text(
        body + f"/* softwrist-mlp-file-sha256 {hashlib.sha256(body.encode()).hexdigest()} */\n"
    )
    with pytest.raises(ValueError, match="SWMLP_DT"):
        load_weights(p)


def test_c_header_refuses_dt_that_is_zero_in_float32(tmp_path):
    with pytest.raises(ValueError, match="dt = 1e-300 .* float32"):
        save_weights(tmp_path / "w.h", random_spec(3, seed=5, dt=1e-300, tau_d=1e-300))
    assert not (tmp_path / "w.h").exists()
