"""Commented YAML text for the model and peer configs that ``avdm-uav fit`` writes.

PyYAML drops comments, so these files are rendered from templates: every key with its unit
and meaning, the fitted values after them. The result loads back with ``from_yaml``.
"""

from __future__ import annotations

from collections.abc import Sequence

from avdm_uav.detectors.config import PeersConfig, PowerLaw
from avdm_uav.model.config import AVDMConfig, MultiscaleConfig, SaturationTable, TextureCurves


def _num(x: float) -> str:
    """Short where that is exact, else the shortest text that reads back to the same float."""
    short = f"{x:.6g}"
    return short if float(short) == x else repr(float(x))


def _flow(values: Sequence[float]) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def _opt(x: float | None) -> str:
    return "null" if x is None else _num(x)


def _str(s: str | None) -> str:
    if s is None:
        return "null"
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _curves(name: str, c: TextureCurves, comment: str) -> list[str]:
    lines = [
        f"    {name}:  # {comment}",
        f"      sharpness: {_flow(c.sharpness)}  # kappa per period node",
        "      response_deg_s:  # q per (period node, speed node); short rows saturate",
    ]
    lines += [f"        - {_flow(row)}" for row in c.response_deg_s]
    return lines


def render_avdm_yaml(config: AVDMConfig, header: Sequence[str] = ()) -> str:
    """The model config as commented YAML."""
    d = config.decoder
    out = [f"# {h}" if h else "#" for h in header]
    out += [
        "# The eye (the authors' ventral camera: 66 x 60 ommatidia, 2 deg apart, 200 frames/s)",
        f"rows: {config.rows}  # ommatidia along the motion axis (image rows; the scene moves top to bottom)",
        f"cols: {config.cols}  # ommatidia across the motion axis",
        f"pixel_pitch_deg: {_num(config.pixel_pitch_deg)}  # phi (Table 1): degrees between neighbouring ommatidia",
        f"frame_rate_hz: {_num(config.frame_rate_hz)}  # frames per second fed to the model",
        "",
        "# Motion layer (Table 1)",
        f"tau_s: {_num(config.tau_s)}  # correlator delay, seconds (whole frames; 1 frame here, the paper's 0.08 s fails)",
        f"alpha: {_num(config.alpha)}  # balance of the HR-balanced detector (Zanker 1999), dimensionless",
        f"persistence_steps: {config.persistence_steps}  # m: frames the persistence of luminance change lasts (eq 3)",
        f"persistence_mu: {_num(config.persistence_mu)}  # mu of p_i = 1 / (1 + exp(mu i)) (eq 4)",
        f"window_s: {_num(config.window_s)}  # response and texture averaged over this window, seconds",
        "",
        "# Validity",
        f"min_contrast: {_num(config.min_contrast)}  # Michelson contrast below which the estimate is invalid",
        f"timestamp_tolerance: {_num(config.timestamp_tolerance)}  # fraction of a frame interval a timestamp may be off",
        f"gap_fill_max_frames: {config.gap_fill_max_frames}  # a gap of up to this many missed frames is bridged (0: every gap restarts the warm-up)",
        f"gap_taint_frames: {config.gap_taint_frames}  # frames after a bridged gap left out of the averaging window",
        "",
        "# Decoding layer",
        "decoder:",
        f"  kind: {d.kind.value}  # paper (eq 9) or calibrated (this project's; see avdm_uav/model/decoder.py)",
        f"  a: {_num(d.a)}  # eq 9 scale: deg/s per (deg^b sqrt(response)); the paper's Matlab value is 48.84",
        f"  b: {_num(d.b)}  # eq 9 exponent of the spatial period; the paper's value is 1",
        f"  direction_deadband: {_num(d.direction_deadband)}  # calibrated: |direction index| below this counts as preferred",
        f"  fitted_pixel_pitch_deg: {_opt(d.fitted_pixel_pitch_deg)}  # the eye the fit holds for (null: not fitted)",
        f"  fitted_frame_rate_hz: {_opt(d.fitted_frame_rate_hz)}",
        f"  fitted_tau_s: {_opt(d.fitted_tau_s)}",
        f"  fitted_by: {_str(d.fitted_by)}  # the command that produced the fit",
    ]
    t = d.table
    if t is None:
        out.append("  table: null  # the calibrated decoder's table; run `avdm-uav fit` to make one")
    else:
        out += [
            "  table:  # the calibrated decoder's monotone maps from q (deg/s) to omega (deg/s)",
            f"    period_nodes_deg: {_flow(t.period_nodes_deg)}  # spatial period nodes, deg",
            f"    omega_nodes_deg_s: {_flow(t.omega_nodes_deg_s)}  # angular velocity nodes, deg/s",
        ]
        out += _curves("smooth", t.smooth, "measured on sine gratings")
        out += _curves("edges", t.edges, "measured on square gratings")
    if d.saturation is not None:  # (``avdm-uav fit`` writes one per multiscale scale, not here)
        out.append("  saturation:  # the calibrated table's correction for natural textures")
        out += _saturation_lines(d.saturation, "    ", "log(omega / omega_table) by sharpness, kappa, q")
    return "\n".join(out) + "\n" + render_multiscale_yaml(d.multiscale)


def _law(p: PowerLaw, indent: str) -> list[str]:
    return [
        f"{indent}decoder:  # omega = a * response^b, fitted on gratings",
        f"{indent}  a: {_num(p.a)}",
        f"{indent}  b: {_num(p.b)}",
        f"{indent}  fitted_by: {_str(p.fitted_by)}",
    ]


def render_peers_yaml(peers: PeersConfig, header: Sequence[str] = ()) -> str:
    """The peer detectors' config as commented YAML."""
    h, hb, c, f = peers.hr, peers.hr_balanced, peers.c_hr, peers.farneback
    out = [f"# {x}" if x else "#" for x in header]
    out += [
        "hr:  # Hassenstein-Reichardt 1956: fully opponent, low-pass delay",
        f"  highpass_s: {_num(h.highpass_s)}  # photoreceptor high-pass time constant, s",
        f"  lowpass_s: {_num(h.lowpass_s)}  # delay filter: first-order low-pass time constant, s",
        *_law(h.decoder, "  "),
        "hr_balanced:  # Zanker et al. 1999: pure delay, partial opponency",
        f"  highpass_s: {_num(hb.highpass_s)}  # photoreceptor high-pass time constant, s",
        f"  tau_s: {_num(hb.tau_s)}  # pure delay, s (whole frames)",
        f"  alpha: {_num(hb.alpha)}  # balance",
        *_law(hb.decoder, "  "),
        "c_hr:  # Cope et al. 2016: ratio of two HR-balanced detectors",
        f"  highpass_s: {_num(c.highpass_s)}  # photoreceptor high-pass time constant, s",
        f"  tau_fast_s: {_num(c.tau_fast_s)}  # the short delay, s",
        f"  tau_slow_s: {_num(c.tau_slow_s)}  # the long delay, s",
        f"  alpha: {_num(c.alpha)}  # balance of both detectors",
        *_law(c.decoder, "  "),
        "farneback:  # OpenCV calcOpticalFlowFarneback; no fit needed (flow in px/frame -> deg/s)",
        f"  pyr_scale: {_num(f.pyr_scale)}  # image scale between pyramid levels",
        f"  levels: {f.levels}  # pyramid levels",
        f"  winsize: {f.winsize}  # averaging window, px",
        f"  iterations: {f.iterations}  # iterations per level",
        f"  poly_n: {f.poly_n}  # pixel neighbourhood of the polynomial expansion",
        f"  poly_sigma: {_num(f.poly_sigma)}  # Gaussian sigma of the expansion",
        f"  border_px: {f.border_px}  # flow this close to the edge is not averaged",
    ]
    return "\n".join(out) + "\n"


def render_multiscale_yaml(ms: MultiscaleConfig | None) -> str:
    """The ``decoder.multiscale`` block, to follow ``render_avdm_yaml``'s output (whose last
    mapping is ``decoder``)."""
    if ms is None:
        return "  multiscale: null  # the multiscale decoder's settings and tables; run `avdm-uav fit`\n"
    out = [
        "  multiscale:  # the multiscale decoder (avdm_uav/model/multiscale.py)",
        f"    factors: {list(ms.factors)}  # pooling factors: the model runs at these multiples of the pitch",
        f"    max_shift_px: {ms.max_shift_px:g}  # per frame, in a scale's pixels: the finest scale moving at most this is used",
        f"    min_period_px: {ms.min_period_px:g}  # a scale needs textures at least this many of its pixels per period",
        f"    min_rows: {ms.min_rows}  # coarser scales leaving fewer pooled rows than this are dropped",
        "    tables:  # one calibrated table per factor (q -> omega), fitted on pooled frames",
    ]
    for k, t in zip(ms.factors, ms.tables, strict=True):
        out.append(f"      - period_nodes_deg: {_exact_flow(t.period_nodes_deg)}  # factor {k}")
        out.append(f"        omega_nodes_deg_s: {_exact_flow(t.omega_nodes_deg_s)}")
        for name, curves in (("smooth", t.smooth), ("edges", t.edges)):
            out.append(f"        {name}:")
            out.append(f"          sharpness: {_exact_flow(curves.sharpness)}")
            out.append("          response_deg_s:")
            out.extend(f"            - {_exact_flow(row)}" for row in curves.response_deg_s)
    if ms.saturation:
        out.append("    saturation:  # one per factor: log(omega / omega_table) for natural textures, by sharpness, kappa, q")
        for k, sat in zip(ms.factors, ms.saturation, strict=True):
            out += _saturation_lines(sat, "      - ", f"factor {k}")
    return "\n".join(out) + "\n"


def _saturation_lines(sat: SaturationTable, first: str, comment: str) -> list[str]:
    """A ``SaturationTable`` as YAML keys, the first line starting with ``first`` (the others
    indented as far)."""
    rest = " " * len(first)
    return [
        f"{first}sharpness_nodes: {_exact_flow(sat.sharpness_nodes)}  # {comment}",
        f"{rest}kappa_nodes: {_exact_flow(sat.kappa_nodes)}",
        f"{rest}q_nodes_deg_s: {_exact_flow(sat.q_nodes_deg_s)}",
        f"{rest}log_ratio: {_fixed_flow(sat.log_ratio)}  # sharpness slowest, then kappa, then q",
    ]


def _exact_flow(values: Sequence[float]) -> str:
    return "[" + ", ".join(repr(float(v)) if not float(v).is_integer() else str(int(v)) for v in values) + "]"


def _fixed_flow(values: Sequence[float]) -> str:
    """Fixed-point text (YAML 1.1 reads ``1e-05`` as a string): exact for values rounded to 5 decimals."""
    text = []
    for v in values:
        t = f"{float(v):.5f}".rstrip("0").rstrip(".")
        text.append("0" if t in ("-0", "") else t)
    return "[" + ", ".join(text) + "]"
