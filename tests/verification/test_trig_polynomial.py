"""The box expansion of :mod:`vatc.verification.trig_polynomial` against a plain reference.

The reference is written here from the trigonometric identities alone: each entry's
coefficients carried to the basis {1, s, u, su, u²} of δ = q − c by the Kronecker product of
the per-axis factors (one dense matrix, no grouping, no chunks), the multi-affine part read
off and the remainder Σ |coefficient|·sup of the other products. The module's terms must be
those, its remainder at least that (and above it only by its rounding allowance), for the
UR5's M and a random URDF chain's M and c2 array; and the polynomial's value at points of the
box must lie within terms ± remainder.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vatc.model import model_of
from vatc.verification import trig_polynomial as tp
from vatc.verification.constants import mass_polynomial, trig_tensors

pytest.importorskip("pinocchio")

from tests.verification.test_urdf_bounds import random_chain  # noqa: E402


def _factor(c: float) -> np.ndarray:
    """Coefficients of {1, cos, sin, cos 2·, sin 2·}(c + δ) in {1, s, u, su, u²}: (5, 5).

    cos(c + δ) = cos c (1 − u) − sin c s, sin(c + δ) = sin c (1 − u) + cos c s, and with
    cos 2δ = 1 − 4u + 2u², sin 2δ = 2s − 2su the same for 2c.
    """
    w = np.zeros((5, 5))  # [new basis, old basis]
    w[0, 0] = 1.0
    cs, sn, c2, s2 = np.cos(c), np.sin(c), np.cos(2 * c), np.sin(2 * c)
    w[:, 1] = [cs, -sn, -cs, 0.0, 0.0]
    w[:, 2] = [sn, cs, -sn, 0.0, 0.0]
    w[:, 3] = [c2, -2 * s2, -4 * c2, 2 * s2, 2 * c2]
    w[:, 4] = [s2, 2 * c2, -4 * s2, -2 * c2, 2 * s2]
    return w


def _reference(arr: tp.TrigArray, c: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, ...]:
    """Terms (3^d, E) and remainder (E,) of every entry on the box c ± r (no rounding
    allowance)."""
    d = arr.d
    kron = np.ones((1, 1))
    for k in range(d):
        kron = np.kron(kron, _factor(c[k]))
    local = np.array(list(itertools.product(range(5), repeat=d))).reshape(-1, d)
    # harmonics past an entry's degree (the degree walk) are exactly 0: their computed
    # values are rounding, counted in coef_err
    harmonic = (local + 1) // 2  # 0, 1, 1, 2, 2
    allowed = np.all(harmonic[None] <= arr.degrees[:, None, :], axis=2)  # (E, 5^d)
    coef = np.where(allowed, arr.coef.reshape(arr.coef.shape[0], -1), 0.0)
    shifted = coef @ kron.T  # (E, 5^d), C order
    multi = np.all(local <= 2, axis=1)
    s, u = np.sin(r), 1 - np.cos(r)
    sup_axis = np.stack([np.ones(d), s, u, s * u, u * u], 1)  # (d, 5)
    sup = np.prod(sup_axis[np.arange(d), local], axis=1)
    rem = np.abs(shifted[:, ~multi]) @ sup[~multi] + arr.coef_err
    return shifted[:, multi].T, rem


def _arrays(tmp_path) -> list[tp.TrigArray]:
    from vatc.scenarios import load_scenario

    ur5 = mass_polynomial(model_of(load_scenario("ur5").model))
    chain = model_of(random_chain(tmp_path, 4, 61)[0])
    small = mass_polynomial(chain)
    assert ur5 is not None and small is not None
    return [ur5, small, trig_tensors(chain)["c2"].array]


@pytest.mark.parametrize("radius", [0.05, 0.7])
def test_expansion_is_the_reference(tmp_path, radius):
    rng = np.random.default_rng(int(100 * radius))
    for arr in _arrays(tmp_path):
        c = rng.uniform(-np.pi, np.pi, (arr.d, 3))
        terms, rem, arcs = arr.expand_entries(c - radius, c + radius)
        assert terms.shape == (3, 3**arr.d, arr.coef.shape[0]) and arcs.shape[:2] == (3, arr.d)
        for b in range(3):
            ref_terms, ref_rem = _reference(arr, c[:, b], np.full(arr.d, radius))
            scale = np.abs(ref_terms).max()
            np.testing.assert_allclose(terms[b], ref_terms, rtol=0, atol=1e-13 * scale)
            # at least the exact remainder, above it only by the rounding allowance
            assert np.all(rem[b] >= ref_rem * (1 - 1e-12))
            assert np.all(rem[b] <= ref_rem * (1 + 1e-9) + 1e-12 * scale)
            assert np.any(ref_rem > 1e-6 * scale)  # a remainder that is no mere rounding


def test_chunks_change_nothing_but_rounding(tmp_path, monkeypatch):
    """Chunks of one box and one entry (CHUNK_CELLS, BATCH_CELLS small), or of a few boxes,
    give the one-piece result."""
    arr = _arrays(tmp_path)[2]  # c2 of the chain: groups of many entries
    rng = np.random.default_rng(7)
    c = rng.uniform(-np.pi, np.pi, (arr.d, 9))
    whole = arr.expand_entries(c - 0.3, c + 0.3)
    for chunk, batch in ((7, 7), (7, 3000)):  # below any group's box: 1 entry; 1 or more boxes
        monkeypatch.setattr(tp, "CHUNK_CELLS", chunk)
        monkeypatch.setattr(tp, "BATCH_CELLS", batch)
        for piece, ref in zip(arr.expand_entries(c - 0.3, c + 0.3), whole, strict=True):
            scale = np.abs(ref).max()
            np.testing.assert_allclose(piece, ref, rtol=1e-12, atol=1e-15 * scale)


def test_values_in_the_box_lie_within_terms_and_remainder(tmp_path):
    """The polynomial at 200 points of each box (its own basis, evaluated directly)."""
    rng = np.random.default_rng(11)
    for arr in _arrays(tmp_path):
        beta = np.array(list(itertools.product(range(3), repeat=arr.d)))
        for radius in (0.1, 1.0):
            c = rng.uniform(-np.pi, np.pi, (arr.d, 2))
            terms, rem, _ = arr.expand_entries(c - radius, c + radius)
            for b in range(2):
                delta = rng.uniform(-radius, radius, (200, arr.d))
                delta[:2] = radius * np.array([[1.0], [-1.0]])  # two corners
                q = c[:, b] + delta  # (200, d)
                basis = np.stack(
                    [np.ones_like(q), np.cos(q), np.sin(q), np.cos(2 * q), np.sin(2 * q)], -1
                )
                value = arr.coef.reshape(arr.coef.shape[0], -1)  # every harmonic computed
                prod = np.ones((200, 1))
                for k in range(arr.d):
                    prod = (prod[:, :, None] * basis[:, k, None, :]).reshape(200, -1)
                exact = prod @ value.T  # (200, E)
                phi = np.stack([np.ones_like(delta), np.sin(delta), 1 - np.cos(delta)], -1)
                mono = np.prod(phi[:, np.arange(arr.d), beta], axis=2)  # (200, 3^d)
                approx = mono @ terms[b]
                slack = 1e-12 * np.abs(exact).max()  # this test's own rounding
                assert np.all(np.abs(exact - approx) <= rem[b] + slack)
