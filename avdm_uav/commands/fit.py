"""``avdm-uav fit``: fit every decoder on a grating set for the configured eye."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from avdm_uav.commands.gratings import eye_for
from avdm_uav.configfiles import render_avdm_yaml, render_peers_yaml
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.experiments.fitting import PEERS_FITTED, FitResult, FitSpec, collect, fit_all
from avdm_uav.model import AVDMConfig
from avdm_uav.progress import Progress

QUICK = FitSpec(
    period_nodes_deg=(10.0, 20.0, 40.0, 80.0),
    omega_nodes_deg_s=(20.0, 60.0, 180.0, 540.0, 1200.0),
    contrasts=(0.5,),
    phases=1,
    min_measure_s=0.3,
    max_measure_s=0.6,
)


def run(
    config: AVDMConfig,
    out: Path,
    peers: PeersConfig | None = None,
    peers_out: Path | None = None,
    spec: FitSpec | None = None,
    acceptance_deg: float | None = None,
    command: str = "avdm-uav fit",
    quiet: bool = False,
) -> FitResult:
    peers = peers if peers is not None else PeersConfig()
    spec = spec if spec is not None else FitSpec()
    eye = eye_for(config, acceptance_deg)
    bar = Progress("fit", stream=None if quiet else sys.stderr)
    peer_names = PEERS_FITTED if peers_out is not None else ()  # without a file to write, the peers are not fitted
    points = collect(config, eye, spec, peer_names, peers=peers, progress=bar.update)
    bar.close()
    result = fit_all(config, spec, points, peers, command)
    fitted = dataclasses.replace(config, decoder=result.decoder)
    header = [
        "AVDM configuration: Table 1 of Wang et al., the eye, and the fitted decoders.",
        f"Decoders fitted by: {command}",
        f"on gratings seen by this eye with a Gaussian acceptance angle of {eye.acceptance_deg:g} deg (FWHM).",
        "Load with AVDMConfig.from_yaml(path); every key is checked.",
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_avdm_yaml(fitted, header))
    if peers_out is not None:
        peers_out.parent.mkdir(parents=True, exist_ok=True)
        peers_out.write_text(
            render_peers_yaml(result.peers, ["Peer detectors of the grating comparison.", f"Power laws fitted by: {command}"])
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
            if peer_names:
                print(f"{name}: omega = {law.a:.6g} * x^{law.b:.6g}")
        q = np.array([p.q_deg_s / p.omega_deg_s for p in points if math.isfinite(p.q_deg_s)])
        print(
            f"{len(points)} gratings; median q/omega {np.median(q):.3f}; wrote {out}" + (f" and {peers_out}" if peers_out else "")
        )
    return result
