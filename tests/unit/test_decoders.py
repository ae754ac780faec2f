"""Decoding: eq 10 fitting, the calibrated decoder, and the fitted-camera check."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from avdm_uav.model import AVDM, AVDMConfig, DecoderKind, Invalid
from avdm_uav.model.decoder import contrast_gate, michelson, paper_omega
from avdm_uav.model.fit import build_curves, fit_paper_decoder, fit_power_law
from avdm_uav.stimuli import Eye, Grating, Waveform, grating_frames


def test_that_the_fit_recovers_a_and_b_from_data_made_with_them() -> None:
    rng = np.random.default_rng(7)
    lam = rng.uniform(10, 80, 200)
    omega = rng.uniform(30, 900, 200)
    a_true, b_true = 61.5, 0.83
    feature = omega / (a_true * lam**b_true)  # exact eq 9 data
    fit = fit_paper_decoder(omega, lam, feature)
    assert fit.a == pytest.approx(a_true, rel=1e-6)
    assert fit.b == pytest.approx(b_true, abs=1e-7)
    assert fit.rms_relative_error < 1e-8


def test_that_the_fit_finds_the_least_squares_optimum_with_noise() -> None:
    rng = np.random.default_rng(8)
    lam = rng.uniform(10, 80, 400)
    omega = rng.uniform(30, 900, 400)
    feature = omega / (48.84 * lam) * np.exp(rng.normal(0, 0.05, 400))
    fit = fit_paper_decoder(omega, lam, feature)
    assert fit.b == pytest.approx(1.0, abs=0.03)

    # Any small step away from the optimum costs more.
    def cost(a: float, b: float) -> float:
        return float(np.sum(((omega - a * lam**b * feature) / omega) ** 2))

    best = cost(fit.a, fit.b)
    for da, db in [(1.01, 0), (0.99, 0), (1, 0.01), (1, -0.01)]:
        assert cost(fit.a * da, fit.b + db) > best


def test_that_paper_omega_is_eq_9() -> None:
    assert paper_omega(48.84, 1.0, 20.0, 0.5, 0.04) == pytest.approx(48.84 * 20 * 1.5 / 1.0 * 0.2)


def test_that_a_power_law_fit_recovers_its_exponent() -> None:
    x = np.geomspace(1e-4, 1e-1, 30)
    a, b = fit_power_law(300.0 * x**0.4, x)
    assert a == pytest.approx(300.0, rel=1e-9) and b == pytest.approx(0.4, abs=1e-12)


def test_that_curves_are_cut_where_the_response_stops_rising() -> None:
    q = np.array([[10.0, 20.0, 30.0, 29.0, 50.0], [10.0, 20.0, 30.0, 40.0, 50.0]])
    c = build_curves((10.0, 20.0), (10.0, 20.0, 30.0, 40.0, 50.0), q, (0.3, 0.4))
    assert c.response_deg_s[0] == (10.0, 20.0, 30.0)
    assert len(c.response_deg_s[1]) == 5


def _decoded(config: AVDMConfig, grating: Grating, n: int = 160) -> float:
    model = AVDM(config)
    frames = grating_frames(grating, Eye(), n)
    vals = [e.omega_deg_s for e in (model.step(f) for f in frames) if e.valid]
    return float(np.mean(vals[20:]))


@pytest.mark.parametrize("waveform", [Waveform.SINE, Waveform.SQUARE])
@pytest.mark.parametrize(("period", "omega"), [(19.0, 100.0), (38.0, 300.0), (54.0, 250.0), (72.0, 600.0), (12.0, 200.0)])
def test_that_the_shipped_calibrated_decoder_is_within_a_few_percent(
    shipped_config: AVDMConfig, waveform: Waveform, period: float, omega: float
) -> None:
    got = _decoded(shipped_config, Grating(period, omega, 0.5, waveform, 1, 33.0))
    assert got == pytest.approx(omega, rel=0.06)


def test_that_the_calibrated_decoder_does_not_depend_on_contrast(shipped_config: AVDMConfig) -> None:
    lo = _decoded(shipped_config, Grating(38.0, 300.0, 0.2, Waveform.SINE, 1, 10.0))
    hi = _decoded(shipped_config, Grating(38.0, 300.0, 1.0, Waveform.SINE, 1, 10.0))
    assert lo == pytest.approx(hi, rel=1e-4)


def test_that_the_calibrated_decoder_reports_motion_the_other_way_as_negative(shipped_config: AVDMConfig) -> None:
    got = _decoded(shipped_config, Grating(30.0, 300.0, 0.6, Waveform.SQUARE, -1, 10.0))
    assert got == pytest.approx(-300.0, rel=0.08)


def test_that_the_paper_decoder_reports_motion_the_other_way_as_positive(shipped_config: AVDMConfig) -> None:
    paper = dataclasses.replace(shipped_config, decoder=dataclasses.replace(shipped_config.decoder, kind=DecoderKind.PAPER))
    fwd = _decoded(paper, Grating(30.0, 300.0, 0.6, Waveform.SINE, 1, 10.0))
    rev = _decoded(paper, Grating(30.0, 300.0, 0.6, Waveform.SINE, -1, 10.0))
    assert 0 < rev < fwd


def test_that_a_decoder_fitted_for_another_camera_is_refused(shipped_config: AVDMConfig) -> None:
    other = dataclasses.replace(shipped_config, frame_rate_hz=100.0, tau_s=0.01)
    with pytest.raises(ConfigError, match="fitted"):
        AVDM(other)


def test_that_the_calibrated_decoder_without_a_table_says_to_fit() -> None:
    cfg = AVDMConfig(decoder=dataclasses.replace(AVDMConfig().decoder, kind=DecoderKind.CALIBRATED))
    with pytest.raises(ConfigError, match="avdm-uav fit"):
        AVDM(cfg)


def test_that_the_paper_preset_keeps_the_papers_delay() -> None:
    cfg = AVDMConfig.preset("paper")
    assert cfg.tau_s == 0.08 and cfg.delay_frames == 16
    assert cfg.decoder.a == 48.84 and cfg.decoder.b == 1.0
    model = AVDM(cfg)
    frames = grating_frames(Grating(38.0, 300.0), Eye(), 80)
    est = [model.step(f) for f in frames][-1]
    assert est.valid or est.reason is not None
    assert not math.isinf(est.omega_deg_s)
    with pytest.raises(ConfigError, match="preset"):
        AVDMConfig.preset("nope")


def test_that_the_calibrated_table_saturates_beyond_its_fastest_node(shipped_config: AVDMConfig) -> None:
    """A q beyond a row's end (a saturating response, or a texture transient) decodes to the
    row's top speed, not to an extrapolation of its flattening end."""
    from avdm_uav.model.decoder import BlendedTable

    table = BlendedTable(shipped_config.decoder.table)
    top = max(shipped_config.decoder.table.omega_nodes_deg_s)
    for period in (8.0, 20.0, 42.0, 120.0):
        ends = [table.omega(period, q, kappa) for q in (2e3, 1e5, 1e9) for kappa in (0.1, 0.3, 0.5)]
        assert all(math.isfinite(w) and 100.0 < w <= top * (1 + 1e-12) for w in ends)
        assert table.omega(period, 1e9, 0.3) == table.omega(period, 2e3, 0.3)  # flat beyond the end
    # and inside the table it is still increasing with q
    qs = np.geomspace(20.0, 400.0, 12)
    ws = [table.omega(30.0, q, 0.4) for q in qs]
    assert np.all(np.diff(ws) > 0)


def test_that_the_contrast_gate_flags_black_and_low_contrast_frames() -> None:
    assert contrast_gate(michelson(0.0, 0.0), 0.02) is Invalid.BLACK_FRAME
    assert contrast_gate(michelson(0.5, 0.5), 0.0) is Invalid.LOW_CONTRAST  # uniform: C = 0 even at no threshold
    assert contrast_gate(0.019, 0.02) is Invalid.LOW_CONTRAST
    assert contrast_gate(0.02, 0.02) is None and contrast_gate(0.6, 0.02) is None
