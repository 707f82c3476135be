"""Population codes (thesis eqs. 3.8, 3.9, 4.3-4.6) and the network layout (Fig. 4.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bodyschema import body
from bodyschema.coding import (
    CHUNK,
    EPS,
    WEIGHTED_REACH,
    CodingError,
    GaussianCode,
    NetworkCodec,
    SigmoidCode,
    make_code,
)

# ------------------------------------------------------------------------------------ hand values


def test_centres_follow_eq_4_4() -> None:
    code = SigmoidCode(-95.0, 10.0, 20)
    assert code.centres[0] == -95.0 and code.centres[-1] == pytest.approx(10.0)
    assert code.centres[6] == pytest.approx(-95 + 6 * 105 / 19)
    assert np.allclose(np.diff(code.centres), 105 / 19)


def test_gaussian_hand_computed() -> None:
    code = GaussianCode(-1.0, 1.0, 5)  # centres -1, -0.5, 0, 0.5, 1; sigma = 0.25
    assert code.sigma == pytest.approx(0.25)
    y = code.encode(-0.3)
    # exp(-(x - mu)^2 / (2 * 0.0625)) for x - mu = 0.7, 0.2, -0.3, -0.8, -1.3
    want = [math.exp(-(d**2) / 0.125) for d in (0.7, 0.2, -0.3, -0.8, -1.3)]
    assert y == pytest.approx(want, rel=1e-12)
    assert y[1] == pytest.approx(0.726149, abs=1e-6) and y[2] == pytest.approx(0.486752, abs=1e-6)


def test_sigmoid_hand_computed() -> None:
    y = SigmoidCode(0.0, 10.0, 3).encode(6.0)  # centres 0, 5, 10
    assert y == pytest.approx([0.9975274, 0.7310586, 0.0179862], abs=1e-7)
    y2 = SigmoidCode(0.0, 10.0, 3, slope=2.0).encode(6.0)
    assert y2 == pytest.approx([1 / (1 + math.exp(-12)), 1 / (1 + math.exp(-2)), 1 / (1 + math.exp(8))])


def test_thesis_decoder_reproduces_fig_4_6() -> None:
    """§4.2.3: first DoF, range [-95, 10], 20 sigmoids; neuron 6 is the one closest to 0.5, at 0.6."""
    code = SigmoidCode(-95.0, 10.0, 20)
    offset = code.centres[6]
    assert round(offset, 1) == -61.8  # eq. 4.5: -95 + 6 (105 / 19)
    y = code.encode(-60.9)  # the target of Fig. 4.6
    y[6] = 0.6  # the network's output for neuron 6
    y[5], y[7] = 0.8, 0.2  # its neighbours are farther from 0.5
    x = code.decode(y, "thesis")
    assert x == pytest.approx(math.log(0.6 / 0.4) + offset, abs=1e-12)
    assert round(float(x), 1) == -61.4  # eq. 4.6
    assert code.decode(code.encode(-60.9)) == pytest.approx(-60.9, abs=1e-10)


def test_gaussian_thesis_decoder_side_from_neighbours() -> None:
    code = GaussianCode(0.0, 10.0, 11)  # centres 0..10, sigma 0.5
    for x in (3.2, 2.8, 0.1, 9.9):
        assert code.decode(code.encode(x), "thesis") == pytest.approx(x, abs=1e-9)


# ------------------------------------------------------------------------------------ round trips


JOINT = st.integers(min_value=0, max_value=13)


@settings(max_examples=60, deadline=None)
@given(j=JOINT, u=st.floats(min_value=0.0, max_value=1.0), kind=st.sampled_from(["gaussian", "sigmoid"]))
def test_round_trip_float64(j: int, u: float, kind: str) -> None:
    lo, hi = body.JOINT_LO[j], body.JOINT_HI[j]
    code = GaussianCode(lo, hi, 20) if kind == "gaussian" else SigmoidCode(lo, hi, 20)
    x = lo + u * (hi - lo)
    y = code.encode(x)
    # the Gaussian inverse sqrt(-2 ln y) at y ~ 1 amplifies float64 rounding to ~1e-7 deg at a centre
    assert code.decode(y, "thesis") == pytest.approx(x, abs=1e-9 if kind == "sigmoid" else 1e-6)
    assert code.decode(y, "lsq") == pytest.approx(x, abs=1e-7)


@settings(max_examples=40, deadline=None)
@given(
    q=st.lists(st.floats(min_value=0.0, max_value=1.0), min_size=14, max_size=14),
    kind=st.sampled_from(["gaussian", "sigmoid"]),
)
def test_round_trip_vectorised_float32(q: list[float], kind: str) -> None:
    lo, hi = body.JOINT_LO, body.JOINT_HI
    code = GaussianCode(lo, hi, 20) if kind == "gaussian" else SigmoidCode(lo, hi, 20)
    x = (lo + np.asarray(q) * (hi - lo))[None].repeat(3, axis=0)
    y = code.encode(x, np.float32)
    assert y.shape == (3, 14, 20) and y.dtype == np.float32
    assert np.allclose(code.decode(y, "thesis"), x, atol=2e-3)
    assert np.allclose(code.decode(y, "lsq"), x, atol=2e-3)


def test_batch_encode_matches_scalar_codes() -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform(body.JOINT_LO, body.JOINT_HI, size=(5, 14))
    batch = GaussianCode(body.JOINT_LO, body.JOINT_HI, 20).encode(x)
    for j in range(14):
        single = GaussianCode(body.JOINT_LO[j], body.JOINT_HI[j], 20)
        assert np.allclose(batch[:, j], single.encode(x[:, j]), rtol=1e-12, atol=1e-300)


def test_lsq_is_robust_to_neuron_noise() -> None:
    rng = np.random.default_rng(0)
    code = SigmoidCode(-95.0, 10.0, 20)
    x = rng.uniform(-95.0, 10.0, 2000)
    y = np.clip(code.encode(x) + rng.normal(0, 0.05, (2000, 20)), 0, 1)
    err_thesis = np.abs(code.decode(y, "thesis") - x).mean()
    err_lsq = np.abs(code.decode(y, "lsq") - x).mean()
    assert err_lsq < 0.5 * err_thesis


def _weighted_by_hand(code: SigmoidCode, y: np.ndarray, j: int | None = None) -> float:
    """The ``weighted`` decoder (module docstring) of one value's activations ``y`` (n,), neuron by
    neuron; ``j``: the component of a code with one range per component."""
    lo, spacing = (float(code.lo), float(code.spacing)) if j is None else (code.lo[j], code.spacing[j])
    hi = lo + (code.n - 1) * spacing
    count = sum(min(max(float(v), 0.0), 1.0) for v in y)  # the population count ...
    i0 = int(np.clip(np.rint(count - 0.5), 0, code.n - 1))  # ... gives the neuron at the crossing
    picked = {min(max(i, 0), code.n - 1) for i in range(i0 - WEIGHTED_REACH, i0 + WEIGHTED_REACH + 1)}
    num = den = 0.0
    for i in sorted(picked):
        v = min(max(float(y[i]), EPS), 1.0 - EPS)
        w = (v * (1.0 - v)) ** 2
        num += w * (math.log(v / (1.0 - v)) / code.slope + lo + i * spacing)
        den += w
    return min(max(num / den, lo), hi)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_weighted_decoder_is_its_formula(dtype: type) -> None:
    rng = np.random.default_rng(5)
    scalar = SigmoidCode(-95.0, 10.0, 20)
    x = np.r_[-95.0, 10.0, -94.9, 9.9, rng.uniform(-95.0, 10.0, 200)]  # the ends: neurons taken once
    y = np.clip(scalar.encode(x, dtype) + rng.normal(0, 0.05, (len(x), 20)), 0, 1).astype(dtype)
    got = scalar.decode(y, "weighted")
    assert got == pytest.approx([_weighted_by_hand(scalar, row) for row in y], abs=1e-9)
    joints = NetworkCodec().joint_out  # one range per joint: (N, 14, 20) activations
    q = rng.uniform(body.JOINT_LO, body.JOINT_HI, size=(30, 14))
    yq = np.clip(joints.encode(q, dtype) + rng.normal(0, 0.02, (30, 14, 20)), 0, 1).astype(dtype)
    want = [[_weighted_by_hand(joints, yq[r, j], j) for j in range(14)] for r in range(30)]
    assert joints.decode(yq, "weighted") == pytest.approx(np.array(want), abs=1e-9)
    assert np.abs(joints.decode(joints.encode(q, dtype), "weighted") - q).max() < 2e-4  # noise-free


# ------------------------------------------------------------------------------------ clipping, errors


def test_out_of_range_values_are_clipped_and_counted() -> None:
    code = SigmoidCode(0.0, 10.0, 5)
    y = code.encode([-3.0, 5.0, 12.0, 10.0])
    assert code.clipped == 2 and code.clipped_total == 2
    assert np.array_equal(y[0], code.encode(0.0)) and np.array_equal(y[2], code.encode(10.0))
    assert np.all(np.isfinite(y))
    code.encode([20.0])
    assert code.clipped == 1 and code.clipped_total == 3


def test_decode_saturated_outputs_is_finite() -> None:
    for code in (SigmoidCode(-95.0, 10.0, 20), GaussianCode(-95.0, 10.0, 20)):
        for y in (np.zeros(20), np.ones(20), np.r_[np.ones(10), np.zeros(10)]):
            for method in ("thesis", "lsq"):
                x = code.decode(y, method)
                assert np.isfinite(x) and -95.0 <= x <= 10.0
    # eps-clipping: all neurons tie, the first (centre 0) is chosen and y = 1 -> 1 - EPS
    assert SigmoidCode(0.0, 100.0, 3).decode([1.0, 1.0, 1.0]) == pytest.approx(math.log((1 - EPS) / EPS))
    assert SigmoidCode(0.0, 10.0, 3).decode([1.0, 1.0, 1.0]) == 10.0  # then projected onto the range


def test_decoding_on_threads_gives_the_same_joints() -> None:
    """``decode_joints`` splits its rows into blocks of CHUNK; on two threads the result is the one
    thread's, to the bit, for every decoder, and the lsq fit is still its own formula's: the curve
    values it fits reproduce the codes of angles it is given (to the fit's tolerance)."""
    from bodyschema import coding

    codec = NetworkCodec()
    rng = np.random.default_rng(3)
    q = rng.uniform(body.JOINT_LO, body.JOINT_HI, size=(2 * coding.CHUNK + 17, 14))
    y = codec.encode_targets(q, np.zeros((len(q), 42)))
    y[:, : codec.n_joint_out] += rng.normal(0.0, 0.01, size=(len(q), codec.n_joint_out))
    for method in coding.DECODERS:
        one = codec.decode_joints(y, method, threads=1)
        np.testing.assert_array_equal(codec.decode_joints(y, method, threads=2), one)
    exact = codec.encode_targets(q, np.zeros((len(q), 42)))
    np.testing.assert_allclose(codec.decode_joints(exact, "lsq", threads=2), q, atol=1e-3)


def test_bad_input_raises_coding_error() -> None:
    code = GaussianCode(body.JOINT_LO, body.JOINT_HI, 20)
    with pytest.raises(CodingError, match="NaN"):
        code.encode(np.full(14, np.nan))
    with pytest.raises(CodingError, match=r"shape \(\.\.\., 14\)"):
        code.encode(np.zeros(13))
    with pytest.raises(CodingError, match="activations"):
        code.decode(np.zeros((14, 19)))
    with pytest.raises(CodingError, match="decoder"):
        code.decode(np.zeros((14, 20)), method="median")
    with pytest.raises(CodingError, match="hi > lo"):
        GaussianCode(1.0, 1.0, 5)
    with pytest.raises(CodingError, match="neurons"):
        SigmoidCode(0.0, 1.0, 1)
    with pytest.raises(CodingError, match="slope"):
        SigmoidCode(0.0, 1.0, 5, slope=0.0)
    with pytest.raises(CodingError, match="kind"):
        make_code({"kind": "cosine", "lo": 0, "hi": 1, "n": 3})


def test_make_code_round_trips_config() -> None:
    code = SigmoidCode(body.JOINT_LO, body.JOINT_HI, 20, slope=0.5)
    again = make_code(code.config())
    assert isinstance(again, SigmoidCode) and again.slope == 0.5
    assert np.array_equal(again.centres, code.centres)


# ------------------------------------------------------------------------------------ network layout


def test_network_codec_layout_is_joint_major() -> None:
    codec = NetworkCodec()
    assert (codec.n_inputs, codec.n_outputs) == (490, 322)
    rng = np.random.default_rng(1)
    q = rng.uniform(body.JOINT_LO, body.JOINT_HI, size=(4, 14))
    a = rng.uniform(-25, 25, size=(4, 14))
    X = codec.encode_inputs(q, a)
    for j in (0, 6, 7, 13):
        jc = GaussianCode(body.JOINT_LO[j], body.JOINT_HI[j], 20)
        assert np.allclose(X[:, 20 * j : 20 * j + 20], jc.encode(q[:, j]))
        ac = GaussianCode(-25.0, 25.0, 15)
        assert np.allclose(X[:, 280 + 15 * j : 280 + 15 * j + 15], ac.encode(a[:, j]))
        assert ac.sigma == pytest.approx(50 / 14 / 2)
    touch = (rng.random((4, 42)) < 0.3).astype(np.uint8)
    Y = codec.encode_targets(q, touch)
    assert np.allclose(Y[:, 20:40], SigmoidCode(body.JOINT_LO[1], body.JOINT_HI[1], 20).encode(q[:, 1]))
    assert np.array_equal(Y[:, 280:], touch) and np.array_equal(codec.touch(Y), touch)
    assert np.allclose(codec.decode_joints(Y), q, atol=1e-9)
    assert np.allclose(codec.decode_joints(Y[:, :280], "lsq"), q, atol=1e-6)


def test_network_codec_gaussian_targets_and_config() -> None:
    codec = NetworkCodec(joint_target="gaussian")
    assert isinstance(codec.joint_out, GaussianCode)
    again = NetworkCodec.from_config(codec.config())
    assert again.config() == codec.config()
    q = np.tile(body.HOME_DEG, (2, 1))
    assert np.allclose(codec.decode_joints(codec.encode_targets(q, np.zeros((2, 42)))), q, atol=1e-9)
    with pytest.raises(CodingError, match="n_inputs"):
        NetworkCodec.from_config({**codec.config(), "n_inputs": 491})
    with pytest.raises(CodingError, match="bad network codec"):
        NetworkCodec.from_config({"joint_neurons": 20})
    with pytest.raises(CodingError, match="joint target"):
        NetworkCodec(joint_target="linear")


def test_network_codec_counts_clipping_and_checks_input() -> None:
    codec = NetworkCodec()
    q = np.tile(body.HOME_DEG, (3, 1))
    a = np.zeros((3, 14))
    a[0, 0], a[1, 3] = 40.0, -30.0  # two actions beyond [-25, 25] deg
    q[2, 4] = 200.0  # wrist pronosupination beyond 90 deg
    codec.encode_inputs(q, a)
    assert codec.clipped["action"] == 2 and codec.clipped["q"] == 1
    with pytest.raises(CodingError, match=r"\(N, 14\)"):
        codec.encode_inputs(np.zeros((3, 7)), a)
    with pytest.raises(CodingError, match=r"\[0, 1\]"):
        codec.encode_targets(q, np.full((3, 42), 2.0))
    with pytest.raises(CodingError, match="rows"):
        codec.encode_inputs(q, a[:2])


def test_network_codec_blocks_count_the_whole_call() -> None:
    # more rows than one block: the counts and the codes cover every block
    codec = NetworkCodec()
    n = CHUNK + 3
    q = np.tile(body.HOME_DEG, (n, 1))
    q[1, 0] = q[n - 1, 0] = -200.0  # one clipped joint in each block
    a = np.zeros((n, 14))
    a[n - 2, 5] = 30.0
    x = codec.encode_inputs(q, a)
    assert codec.clipped["q"] == 2 and codec.clipped["action"] == 1
    assert np.array_equal(x[n - 1, :20], codec.joint_in.encode(q[n - 1 : n], count=False)[0, 0])
    codec.encode_targets(q, np.zeros((n, 42)))
    assert codec.clipped["q_next"] == 2 and codec.joint_out.clipped_total == 2


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_mirror_layout_is_the_code_of_the_mirror_image(seed: int) -> None:
    codec = NetworkCodec()
    rng = np.random.default_rng(seed)
    q = rng.uniform(body.JOINT_LO - 5, body.JOINT_HI + 5, size=(6, 14))  # clipped ones too
    a = rng.uniform(-30, 30, size=(6, 14))
    touch = (rng.random((6, 42)) < 0.3).astype(np.uint8)
    inputs, outputs, known = codec.mirror_layout()
    mj = body.MIRROR_JOINTS
    image_touch = np.zeros_like(touch)
    has = body.MIRROR_REGIONS > 0
    image_touch[:, has] = touch[:, body.MIRROR_REGIONS[has] - 1]  # region r of the image: its image's on q
    X, Xm = codec.encode_inputs(q, a), codec.encode_inputs(q[:, mj], a[:, mj])
    np.testing.assert_array_equal(X[:, inputs], Xm)
    Y, Ym = codec.encode_targets(q, touch), codec.encode_targets(q[:, mj], image_touch)
    np.testing.assert_array_equal(Y[:, outputs][:, known], Ym[:, known])
    assert known.sum() == 322 - 4 and not known[280 + np.array([10, 11, 31, 32])].any()


def test_joint_blocks_read_each_joints_own_codes() -> None:
    codec = NetworkCodec(joint_neurons=12, action_neurons=9)
    blocks = codec.joint_blocks()
    assert len(blocks) == 28
    assert blocks[2] == (12, 24, 12, 24) and blocks[3] == (168 + 9, 168 + 18, 12, 24)
    covered = np.zeros((codec.n_inputs, codec.n_outputs), dtype=int)
    for r0, r1, c0, c1 in blocks:
        covered[r0:r1, c0:c1] += 1
    assert covered.max() == 1 and covered[:, codec.n_joint_out :].sum() == 0  # touch reads no input
    assert (covered.sum(axis=1) == 12).all()  # every input feeds its own joint's 12 outputs
