import numpy as np
import pytest

from hqp_compare.linalg import (
    damped_pinv,
    max_feasible_scale,
    null_projector,
    null_space_basis,
    row_space_basis,
)


def test_damped_pinv_is_exact_away_from_singularities(rng):
    for _ in range(50):
        J = rng.normal(size=(int(rng.integers(1, 4)), 6))
        np.testing.assert_allclose(damped_pinv(J), np.linalg.pinv(J), atol=1e-10)


def test_damped_pinv_is_damped_least_squares_near_singularity():
    # J with singular values 1 and 1e-4 (< threshold 1e-2): lambda^2 = (1 - 1e-4) * damping^2
    U, V = np.eye(2), np.eye(3)[:2]
    s = np.array([1.0, 1e-4])
    J = U @ np.diag(s) @ V
    damping, threshold = 1e-2, 1e-2
    lam2 = (1 - (1e-4 / threshold) ** 2) * damping**2
    expected = J.T @ np.linalg.inv(J @ J.T + lam2 * np.eye(2))  # closed form of DLS
    np.testing.assert_allclose(damped_pinv(J, damping, threshold), expected, atol=1e-12)
    assert np.abs(damped_pinv(J)).max() < 1.0 / (2 * np.sqrt(lam2)) + 1e-9  # bounded gain


def test_rank_deficient_pinv_and_projectors(rng):
    a = rng.normal(size=5)
    J = np.vstack((a, 2 * a, np.zeros(5)))  # rank 1
    P = null_projector(J)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    np.testing.assert_allclose(J @ P, 0, atol=1e-12)
    assert np.isclose(np.trace(P), 4)
    Z = null_space_basis(J)
    assert Z.shape == (5, 4)
    np.testing.assert_allclose(Z.T @ Z, np.eye(4), atol=1e-12)
    assert row_space_basis(J).shape == (1, 5)
    assert np.all(np.isfinite(damped_pinv(J)))


def brute_force_scale(u, lo, hi, grid=200_001):
    betas = np.linspace(0, 1, grid)[1:]
    ok = np.all((betas[:, None] * u >= lo - 1e-12) & (betas[:, None] * u <= hi + 1e-12), axis=1)
    return betas[ok].max() if ok.any() else 0.0


def test_max_feasible_scale_matches_brute_force(rng):
    for _ in range(200):
        n = 5
        u = rng.normal(size=n) * rng.choice([0.1, 10, 50])
        u[rng.random(n) < 0.2] = 0.0
        lo = -rng.uniform(0.5, 10, n)
        hi = rng.uniform(0.5, 10, n)
        assert abs(max_feasible_scale(u, lo, hi) - brute_force_scale(u, lo, hi)) < 1e-5


def test_max_feasible_scale_empty_and_boxes_without_zero():
    assert max_feasible_scale(np.array([1.0, 0.0]), np.array([-1, 0.5]), np.array([1, 1.0])) == 0
    # box [2, 3] with u = 4: beta in [0.5, 0.75]
    assert max_feasible_scale(np.array([4.0]), np.array([2.0]), np.array([3.0])) == 0.75
    assert max_feasible_scale(np.array([1.0]), np.array([2.0]), np.array([3.0])) == 0.0


def _in_place_pairs():
    """A compiled function returning, per helper, the allocating kernel's result and the in-place
    one's (written into the first entries of flat buffers, as the SNS store does)."""
    numba = pytest.importorskip("numba")
    from hqp_compare.kernels import jacobi_svd as ks
    from hqp_compare.kernels import linalg as kl
    from hqp_compare.kernels import null_space_bases as kb

    @numba.njit
    def pairs(A, x, y, B, V, r):
        m, k = A.shape
        buf = np.full(4 * (m + k) * (m + k), np.nan)
        mv = buf[:m]
        kl.matvec_into(A, x, mv)
        vectors = (kl.matvec(A, x), mv.copy())
        f = B.shape[1]
        C = buf[: m * f].reshape((m, f))
        kl.matmul_into(A, B, C)
        products = (kl.matmul(A, B), C.copy())
        X = buf[: k * k].reshape((k, k))  # Z = I (k x k): X holds Z on entry
        for i in range(k):
            for t in range(k):
                X[i, t] = 1.0 if i == t else 0.0
        H = buf[k * k : k * k + k * r].reshape((k, r))
        kb.reflect_into(X, V, r, H, buf[2 * k * k : 2 * k * k + r])
        bases = (kb.reflect_complement(np.eye(k), V, r), X[:, r:].copy())
        W1 = A.copy()
        W2 = A.copy()
        G1 = np.eye(m)
        G2 = np.eye(m)
        sweeps = ks.jacobi_rows(W1, m, G1, m)
        sweeps2 = ks.jacobi_rows_into(W2, m, G2, m, buf[: max(m, 1)])
        sweeps = (np.array([float(sweeps)]), np.array([float(sweeps2)]))
        return vectors + products + bases + (W1, W2, G1, G2) + sweeps

    return pairs


def test_in_place_helpers_equal_the_allocating_ones_bitwise(rng):
    pairs = _in_place_pairs()
    for _ in range(30):
        m, k = int(rng.integers(1, 5)), int(rng.integers(5, 9))
        A = rng.normal(size=(m, k))
        A[rng.random((m, k)) < 0.2] = 0.0
        x, y = rng.normal(size=k), rng.normal(size=k)
        B = rng.normal(size=(k, int(rng.integers(1, 6))))
        r = int(rng.integers(1, 4))
        V = np.linalg.qr(rng.normal(size=(k, r)))[0].T.copy()
        out = pairs(A, x, y, B, V, r)
        for allocated, in_place in zip(out[::2], out[1::2], strict=True):  # (pairs)
            assert allocated.tobytes() == in_place.tobytes()


def _into_buffers():
    """Compiled calls of the in-place helpers that have no allocating twin, writing into the
    first entries of a flat buffer as the SNS store does."""
    numba = pytest.importorskip("numba")
    from hqp_compare.kernels import linalg as kl
    from hqp_compare.kernels import pseudo_inverse as kp

    @numba.njit
    def products(A, x, y):
        m = A.shape[0]
        buf = np.full(2 * m + 2, np.nan)
        ax, ay = buf[:m], buf[m : 2 * m]
        kl.matvec2_into(A, x, y, ax, ay)
        return ax.copy(), ay.copy()

    @numba.njit
    def inverse(W, s, order, damped, damping, threshold):
        m, f = W.shape
        F = np.full(m * f + 3, np.nan)[: m * f].reshape((m, f))
        kp.factors_into(W, s, order, min(m, f), damped, damping, threshold, F)
        return F.copy()

    return products, inverse


def test_the_paired_products_are_the_two_products(rng):
    products, _ = _into_buffers()
    for _ in range(30):
        A = rng.normal(size=(int(rng.integers(1, 6)), int(rng.integers(1, 9))))
        x, y = rng.normal(size=A.shape[1]), rng.normal(size=A.shape[1])
        ax, ay = products(A, x, y)
        np.testing.assert_allclose(ax, A @ x, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(ay, A @ y, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("damped", [False, True])
def test_the_inverse_factors_give_the_damped_pseudo_inverse(rng, damped):
    """From the SVD ``M = G.T @ W`` (orthogonal rows ``W``), ``F.T @ (G @ x)`` is ``M^+ x``, or
    with damping ``damped_pinv(M) @ x``: computed by numpy's SVD here."""
    _, inverse = _into_buffers()
    damping, threshold = 0.1, 0.5
    for _ in range(30):
        m, f = int(rng.integers(1, 4)), int(rng.integers(4, 8))
        M = rng.normal(size=(m, f)) * rng.choice([1e-2, 1.0])
        U, s, Vt = np.linalg.svd(M, full_matrices=False)
        W, G = s[:, None] * Vt, U.T.copy()  # M = G.T @ W
        perm = rng.permutation(m)  # the kernel reads the rows in the order given
        W, G, s = W[perm].copy(), G[perm].copy(), s[perm].copy()
        order = np.argsort(-s, kind="stable").astype(np.int64)
        F = inverse(W, s, order, damped, damping, threshold)
        x = rng.normal(size=m)
        expected = damped_pinv(M, damping, threshold) if damped else np.linalg.pinv(M)
        np.testing.assert_allclose(F.T @ (G @ x), expected @ x, rtol=1e-10, atol=1e-12)
