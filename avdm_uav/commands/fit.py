"""``avdm-uav fit``: fit every decoder on a grating set for the configured eye.

It writes only the files it is told to (``--out``, and ``--peers-out`` when given) and never
replaces an existing file, a shipped config above all, without ``--force``; that is checked
before the fit (about 70 s) starts, so a refusal costs nothing and writes nothing.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from avdm_common.errors import AVDMError
from avdm_uav import paths
from avdm_uav.commands.gratings import eye_for
from avdm_uav.configfiles import render_avdm_yaml, render_peers_yaml
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.experiments.fitting import (
    PEERS_FITTED,
    FitResult,
    FitSpec,
    collect,
    collect_multiscale,
    collect_saturation,
    fit_all,
    fit_multiscale,
    fit_saturation,
)
from avdm_uav.model import AVDMConfig
from avdm_uav.progress import Progress
from avdm_uav.stimuli import Eye

QUICK = FitSpec(
    period_nodes_deg=(10.0, 20.0, 40.0, 80.0),
    omega_nodes_deg_s=(20.0, 60.0, 180.0, 540.0, 1200.0),
    contrasts=(0.5,),
    phases=1,
    min_measure_s=0.3,
    max_measure_s=0.6,
    multiscale_widths=(1.0,),
    saturation_kinds=("pink", "dots"),
    saturation_seeds=(1,),
    saturation_scales_deg=(9.0,),
)


class OutputRefused(AVDMError):
    """An output of ``fit`` that it will not write: an existing file or a shipped config
    without ``force``, a directory, or the same file named twice."""


def _is_shipped(resolved: Path) -> bool:
    """Whether a resolved path lies under the package's ``configs/`` (read at call time, so
    tests can point it elsewhere)."""
    return resolved.is_relative_to(paths.CONFIG_DIR.resolve())


def check_outputs(outputs: dict[str, Path], force: bool = False) -> None:
    """Raises ``OutputRefused`` (one line naming the file) unless every output may be written.

    ``outputs`` maps the option that named each file (``--out``) to its path. Paths are
    compared resolved, symlinks followed (a dangling symlink counts as an existing file: writing
    through it would create its target). An existing file is refused without ``force``; one
    under the package's ``configs/`` is named as a shipped config. A new file under ``configs/``
    (``configs/avdm_30hz.yaml``) is fine. A directory, or two options naming one file, are
    refused even with ``force``.
    """
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        resolved = path.resolve()
        shown = str(path) if resolved == path.absolute() else f"{path} (-> {resolved})"
        if resolved in seen:
            raise OutputRefused(f"{option} {shown} is the same file as {seen[resolved]}; give two different files")
        seen[resolved] = option
        if resolved.is_dir():
            raise OutputRefused(f"{option} {shown} is a directory; give a file name")
        if force or not (os.path.lexists(path) or resolved.exists()):
            continue
        if _is_shipped(resolved):
            raise OutputRefused(f"{option} {shown} is a shipped config (under {paths.CONFIG_DIR}); pass --force to overwrite it")
        raise OutputRefused(f"{option} {shown} exists; pass --force to overwrite it")


def fit_for_eye(
    config: AVDMConfig,
    eye: Eye,
    spec: FitSpec,
    peers: PeersConfig,
    fit_peers: bool,
    command: str,
    progress: Callable[[int, int], None] | None = None,
) -> FitResult:
    """The expensive part (about 4 min with the full spec at 200 frames/s): render the
    gratings and fit eq 9, the calibrated table, the multiscale decoder's tables (on pooled
    frames, through several imaging models) and, if asked, the peers."""
    points = collect(config, eye, spec, PEERS_FITTED if fit_peers else (), peers=peers, progress=progress)
    result = fit_all(config, spec, points, peers, command)
    ms = fit_multiscale(config, spec, collect_multiscale(config, spec, progress=progress))
    if spec.saturation:
        fitted = dataclasses.replace(config, decoder=dataclasses.replace(result.decoder, multiscale=ms))
        ms = fit_saturation(fitted, spec, collect_saturation(fitted, spec, progress=progress))
    return dataclasses.replace(result, decoder=dataclasses.replace(result.decoder, multiscale=ms))


def _write(path: Path, text: str, force: bool) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w" if force else "x") as f:  # "x": a file that appeared during the fit is not replaced
        f.write(text)


def run_saturation(
    config: AVDMConfig,
    out: Path,
    spec: FitSpec | None = None,
    command: str = "avdm-uav fit --only saturation",
    quiet: bool = False,
    force: bool = False,
) -> AVDMConfig:
    """Refit only the multiscale tables' correction for natural textures
    (``decoder.multiscale.saturation``) of an already fitted ``config``, keeping every other fit
    bit for bit, and write the config to ``out`` (same refusals as :func:`run`)."""
    ms = config.decoder.multiscale
    if ms is None or not ms.tables:
        raise OutputRefused("--only saturation needs a config with fitted multiscale tables; run a full `avdm-uav fit` first")
    check_outputs({"--out": out}, force)
    spec = spec if spec is not None else FitSpec()
    bar = Progress("fit saturation", stream=None if quiet else sys.stderr)
    points = collect_saturation(config, spec, progress=bar.update)
    bar.close()
    fitted = dataclasses.replace(
        config, decoder=dataclasses.replace(config.decoder, multiscale=fit_saturation(config, spec, points))
    )
    header = [
        "AVDM configuration: Table 1 of Wang et al., the eye, and the fitted decoders.",
        f"Decoders fitted by: {config.decoder.fitted_by or 'unknown'}",
        f"The multiscale tables' correction for natural textures fitted by: {command}",
        "Load with AVDMConfig.from_yaml(path); every key is checked.",
    ]
    check_outputs({"--out": out}, force)
    _write(out, render_avdm_yaml(fitted, header), force)
    if not quiet:
        counts = ", ".join(f"scale {k}: {len(v)}" for k, v in points.items())
        print(f"saturation correction: points per scale {counts}; wrote {out}")
    return fitted


def run(
    config: AVDMConfig,
    out: Path,
    peers: PeersConfig | None = None,
    peers_out: Path | None = None,
    spec: FitSpec | None = None,
    acceptance_deg: float | None = None,
    command: str = "avdm-uav fit",
    quiet: bool = False,
    force: bool = False,
) -> FitResult:
    """Fit the decoders for ``config``'s eye and write the fitted config to ``out`` (and the
    peers' power laws to ``peers_out`` if given; without it the peers are not fitted).
    Refuses (``OutputRefused``, before fitting) to replace an existing file without ``force``."""
    outputs = {"--out": out} | ({"--peers-out": peers_out} if peers_out is not None else {})
    check_outputs(outputs, force)
    peers = peers if peers is not None else PeersConfig()
    spec = spec if spec is not None else FitSpec()
    eye = eye_for(config, acceptance_deg)
    bar = Progress("fit", stream=None if quiet else sys.stderr)
    result = fit_for_eye(config, eye, spec, peers, peers_out is not None, command, progress=bar.update)
    bar.close()
    points = result.points
    fitted = dataclasses.replace(config, decoder=result.decoder)
    header = [
        "AVDM configuration: Table 1 of Wang et al., the eye, and the fitted decoders.",
        f"Decoders fitted by: {command}",
        f"on gratings seen by this eye with a Gaussian acceptance angle of {eye.acceptance_deg:g} deg (FWHM).",
        "Load with AVDMConfig.from_yaml(path); every key is checked.",
    ]
    check_outputs(outputs, force)  # again: nothing written if a file appeared during the fit
    _write(out, render_avdm_yaml(fitted, header), force)
    if peers_out is not None:
        _write(
            peers_out,
            render_peers_yaml(result.peers, ["Peer detectors of the grating comparison.", f"Power laws fitted by: {command}"]),
            force,
        )
    if not quiet:
        t = result.decoder.table
        reach = [t.omega_nodes_deg_s[len(r) - 1] for r in t.smooth.response_deg_s] if t else []
        print(
            f"eq 9 (a, b) = ({result.decoder.a:.6g}, {result.decoder.b:.6g}); rms relative error {100 * result.paper_rms_rel_error:.1f}% on sine gratings"
        )
        if t is not None and reach:
            print(
                f"calibrated table: {len(t.period_nodes_deg)} periods x {len(t.omega_nodes_deg_s)} speeds; "
                f"decodable up to {min(reach):.0f}-{max(reach):.0f} deg/s depending on period"
            )
        for name, law in (
            ("hr", result.peers.hr.decoder),
            ("hr-balanced", result.peers.hr_balanced.decoder),
            ("c-hr", result.peers.c_hr.decoder),
        ):
            if peers_out is not None:
                print(f"{name}: omega = {law.a:.6g} * x^{law.b:.6g}")
        ms = result.decoder.multiscale
        if ms is not None and ms.tables:
            print(
                f"multiscale: factors {list(ms.factors)}, period nodes per scale {[len(t.period_nodes_deg) for t in ms.tables]}"
            )
        q = np.array([p.q_deg_s / p.omega_deg_s for p in points if math.isfinite(p.q_deg_s)])
        median = f"; median q/omega {np.median(q):.3f}" if q.size else ""
        print(f"{len(points)} gratings{median}; wrote {out}" + (f" and {peers_out}" if peers_out else ""))
    return result
