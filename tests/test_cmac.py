"""CMAC and CA-CMAC (B6 on synthetic CPG-like inputs): accuracy, learning speed, untrained cells, special case."""
import numpy as np
import pytest

from controller.matsuoka.cmac import Cmac, CmacConfig, normalised_inputs, predict_parallel, rmse, train_parallel

N = 301
PERIOD_S = 2.0


def _cpg_like(n=2 * N, phase=0.0):
    """A sine-capped oscillator-like output and its derivative, 301 samples per period, plus a target (deg)."""
    t = np.arange(n) * PERIOD_S / N
    w = 2 * np.pi / PERIOD_S
    y = 2.0 * np.sin(w * t + phase) + 0.3 * np.sin(2 * w * t + 0.5 + 2 * phase)
    ydot = 2.0 * w * np.cos(w * t + phase) + 0.6 * w * np.cos(2 * w * t + 0.5 + 2 * phase)
    target = np.degrees(0.47 * np.sin(w * t - 0.7) + 0.2 * np.sin(2 * w * t))    # ~60 deg range
    return normalised_inputs(y, ydot), target


@pytest.fixture(scope="module")
def six():
    xs, ts = zip(*(_cpg_like(phase=k * np.pi / 3) for k in range(6)))
    targets = np.stack(ts) * np.linspace(0.5, 1.0, 6)[:, None]        # six joints, different ranges
    train_in = [x[:N] for x in xs]
    test_in = [x[N:] for x in xs]
    ca = train_parallel(train_in, targets[:, :N], CmacConfig(credit_assigned=True), epochs=30)
    conv = train_parallel(train_in, targets[:, :N], CmacConfig(credit_assigned=False), epochs=30)
    return ca, conv, test_in, targets[:, N:]


def test_cacmac_test_rmse_below_one_degree_per_joint(six):
    ca, _, test_in, test_t = six
    pred, stats = predict_parallel(ca.cmacs, test_in)
    per = [rmse(pred[j], test_t[j]) for j in range(6)]
    print("\nCA-CMAC test RMSE (deg):", np.round(per, 3))
    assert max(per) < 1.0
    assert all(s.untrained_cell_hits == 0 and s.out_of_range == 0 for s in stats)


def test_cacmac_reaches_one_degree_in_fewer_epochs(six):
    ca, conv, _, _ = six
    print(f"\nepochs to 1 deg: CA-CMAC {ca.epochs_to_tol_all}, CMAC {conv.epochs_to_tol_all}; "
          f"epoch-1 RMSE {ca.train_rmse[0].max():.2f} vs {conv.train_rmse[0].max():.2f} deg")
    assert ca.epochs_to_tol_all is not None and conv.epochs_to_tol_all is not None
    assert ca.epochs_to_tol_all < conv.epochs_to_tol_all
    for j in range(6):
        assert ca.epochs_to_tol[j] <= conv.epochs_to_tol[j]
    # both keep improving: the final training error is far below the first epoch's
    assert np.all(ca.train_rmse[-1] < 0.2 * ca.train_rmse[0])


def test_untrained_cells_are_reported_not_silent():
    x, t = _cpg_like()
    half = x[:N][x[:N, 1] > 0]                              # train only where ydot > 0
    c = Cmac.for_inputs(x[:N])
    c.train_epoch(half, t[:N][x[:N, 1] > 0])
    y, stats = c.predict(x[N:])
    assert stats.untrained_cell_hits > 0
    assert stats.samples_all_untrained > 0                   # the ydot < 0 half is unknown
    assert np.all(np.isfinite(y))
    # and inputs outside the training range are counted (and clamped)
    _, s2 = c.predict(np.array([[100.0, 0.0], [0.0, 0.0]]))
    assert s2.out_of_range == 1


def test_conventional_cmac_is_the_special_case_of_ca():
    x, t = _cpg_like()
    same = np.repeat(x[:1], 5, axis=0)                      # one input: all addressed cells share one count
    a, b = Cmac.for_inputs(x), Cmac.for_inputs(x, CmacConfig(credit_assigned=False))
    a.train_epoch(same, np.full(5, 7.0) + np.arange(5))
    b.train_epoch(same, np.full(5, 7.0) + np.arange(5))
    assert np.allclose(a.predict(x[:40])[0], b.predict(x[:40])[0], atol=1e-12)
    # with unequal counts (a sequence of overlapping inputs) the credit rule differs
    a.train_epoch(x[:N], t[:N])
    b.train_epoch(x[:N], t[:N])
    assert np.max(np.abs(a.predict(x[:N])[0] - b.predict(x[:N])[0])) > 1e-3


def test_albus_addressing_generalises_locally():
    c = Cmac(np.array([0.0, 0.0]), np.array([1.0, 1.0]))
    q = lambda lv: np.array([[lv / 100 + 1e-9, 0.5]])       # noqa: E731 - input at quantisation level lv
    k0 = set(c.keys(q(40))[0][0])
    assert len(k0) == 8
    assert len(k0 & set(c.keys(q(41))[0][0])) == 7          # one quantum apart: C - 1 shared cells
    assert len(k0 & set(c.keys(q(48))[0][0])) == 0          # C quanta apart: none


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="alpha"):
        CmacConfig(alpha=2.5)
    with pytest.raises(ValueError, match="levels"):
        CmacConfig(levels=4)
    with pytest.raises(ValueError, match="targets"):
        Cmac.for_inputs(np.zeros((3, 2)) + np.arange(3)[:, None]).train_epoch(np.zeros((3, 2)), np.zeros(2))
