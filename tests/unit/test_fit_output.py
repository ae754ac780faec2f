"""``avdm-uav fit`` writes only where it is told and never replaces a file without --force
(issue #12, "Before refitting anything"). The fit itself is replaced by a stub: no grating is
rendered, and the real ``configs/`` is never written (the shipped-configs directory is pointed
at a temporary copy)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from avdm_uav import paths
from avdm_uav.cli import main
from avdm_uav.commands import fit
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.experiments.fitting import FitResult, FitSpec
from avdm_uav.model import AVDMConfig
from avdm_uav.stimuli import Eye
from tests.conftest import CONFIGS

SPECS: list[FitSpec] = []  # the spec of every stubbed fit of the running test (``fits`` clears it)


@pytest.fixture
def fits(monkeypatch: pytest.MonkeyPatch) -> list[bool]:
    """Replaces the expensive fit with a stub; the list records one entry (fit_peers) per fit,
    ``SPECS`` the spec it was given."""
    calls: list[bool] = []
    SPECS.clear()

    def stub(
        config: AVDMConfig, eye: Eye, spec: FitSpec, peers: PeersConfig, fit_peers: bool, command: str, progress: object = None
    ) -> FitResult:
        calls.append(fit_peers)
        SPECS.append(spec)
        return FitResult(decoder=config.decoder, peers=peers, points=[], paper_rms_rel_error=0.0)

    monkeypatch.setattr(fit, "fit_for_eye", stub)
    return calls


@pytest.fixture
def shipped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the shipped avdm.yaml and peers.yaml that stands for the package's configs/."""
    configs = tmp_path / "configs"
    configs.mkdir()
    for name in ("avdm.yaml", "peers.yaml"):
        shutil.copy(CONFIGS / name, configs / name)
    monkeypatch.setattr(paths, "CONFIG_DIR", configs)
    return configs


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str], fits: list[bool], needle: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("avdm-uav fit: error: ") and needle in err and "--force" in err
    assert fits == []  # refused before fitting
    return err


def test_that_fit_without_out_is_a_usage_error(fits: list[bool], capsys: pytest.CaptureFixture[str]) -> None:
    before = {p: p.read_bytes() for p in (CONFIGS / "avdm.yaml", CONFIGS / "peers.yaml")}
    with pytest.raises(SystemExit) as info:
        main(["fit", "--quick"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--out" in err and "required" in err
    assert fits == []
    assert {p: p.read_bytes() for p in before} == before


def test_that_a_new_file_is_written_and_the_peers_only_when_asked(
    tmp_path: Path, shipped: Path, fits: list[bool], capsys: pytest.CaptureFixture[str]
) -> None:
    before = {p: p.read_bytes() for p in shipped.iterdir()}
    out = tmp_path / "new" / "avdm_30hz.yaml"
    assert main(["fit", "--frame-rate-hz", "30", "--tau-s", "0.0333333", "--no-peers", "--out", str(out)]) == 0
    assert fits == [False]
    assert AVDMConfig.from_yaml(out).frame_rate_hz == 30.0
    assert sorted(p.name for p in tmp_path.rglob("*.yaml") if p.parent != shipped) == ["avdm_30hz.yaml"]
    assert {p: p.read_bytes() for p in shipped.iterdir()} == before  # the shipped configs untouched

    peers_out = tmp_path / "peers_fitted.yaml"
    assert main(["fit", "--out", str(tmp_path / "b.yaml"), "--peers-out", str(peers_out)]) == 0
    assert fits == [False, True]
    PeersConfig.from_yaml(peers_out)
    assert "wrote" in capsys.readouterr().out


def test_that_a_new_file_in_the_configs_directory_is_fine(shipped: Path, fits: list[bool]) -> None:
    # the README's 30 Hz recipe: --out configs/avdm_30hz.yaml
    assert (
        main(["fit", "--frame-rate-hz", "30", "--tau-s", "0.0333333", "--no-peers", "--out", str(shipped / "avdm_30hz.yaml")])
        == 0
    )
    assert (shipped / "avdm_30hz.yaml").is_file()


@pytest.mark.parametrize(("option", "name"), [("--out", "avdm.yaml"), ("--peers-out", "peers.yaml")])
def test_that_a_shipped_config_is_refused_without_force_and_replaced_with_it(
    option: str, name: str, tmp_path: Path, shipped: Path, fits: list[bool], capsys: pytest.CaptureFixture[str]
) -> None:
    target = shipped / name
    before = target.read_bytes()
    argv = ["fit", "--out", str(tmp_path / "o.yaml"), "--peers-out", str(tmp_path / "p.yaml")]
    argv[argv.index(option) + 1] = str(target)
    err = _refused(argv, capsys, fits, "shipped config")
    assert str(target) in err
    assert target.read_bytes() == before
    assert not (tmp_path / "o.yaml").exists() and not (tmp_path / "p.yaml").exists()  # nothing written

    target.write_bytes(before + b"# a line the fit does not write\n")  # (the stub's fit may give the same bytes)
    assert main([*argv, "--force"]) == 0
    assert fits == [True]
    assert b"a line the fit does not write" not in target.read_bytes()  # replaced
    assert "fitted by" in target.read_text().lower()


def test_that_a_symlink_to_a_shipped_config_is_refused(
    tmp_path: Path, shipped: Path, fits: list[bool], capsys: pytest.CaptureFixture[str]
) -> None:
    link = tmp_path / "link.yaml"
    link.symlink_to(shipped / "avdm.yaml")
    before = (shipped / "avdm.yaml").read_bytes()
    err = _refused(["fit", "--out", str(link)], capsys, fits, "shipped config")
    assert str(link) in err and str((shipped / "avdm.yaml").resolve()) in err
    # the configs directory reached through a symlinked directory
    linked_dir = tmp_path / "cfg"
    linked_dir.symlink_to(shipped, target_is_directory=True)
    _refused(["fit", "--out", str(linked_dir / "avdm.yaml")], capsys, fits, "shipped config")
    assert (shipped / "avdm.yaml").read_bytes() == before


def test_that_a_dangling_symlink_counts_as_an_existing_file(
    tmp_path: Path, shipped: Path, fits: list[bool], capsys: pytest.CaptureFixture[str]
) -> None:
    link = tmp_path / "dangling.yaml"
    link.symlink_to(tmp_path / "nowhere.yaml")
    _refused(["fit", "--out", str(link)], capsys, fits, "exists")
    assert not (tmp_path / "nowhere.yaml").exists()


def test_that_an_existing_file_is_refused_without_force(
    tmp_path: Path, shipped: Path, fits: list[bool], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mine.yaml"
    out.write_text("keep me\n")
    err = _refused(["fit", "--no-peers", "--out", str(out)], capsys, fits, "exists")
    assert str(out) in err and "shipped" not in err
    assert out.read_text() == "keep me\n"
    assert main(["fit", "--no-peers", "--out", str(out), "--force"]) == 0
    assert out.read_text() != "keep me\n"


def test_that_the_same_file_twice_or_a_directory_is_refused_even_with_force(
    tmp_path: Path, shipped: Path, fits: list[bool], capsys: pytest.CaptureFixture[str]
) -> None:
    same = tmp_path / "same.yaml"
    assert main(["fit", "--out", str(same), "--peers-out", str(same), "--force"]) == 2
    assert "same file" in capsys.readouterr().err
    assert main(["fit", "--out", str(tmp_path), "--force"]) == 2
    assert "directory" in capsys.readouterr().err
    assert fits == [] and not same.exists()


def test_that_a_file_that_appears_during_the_fit_is_not_replaced(
    tmp_path: Path, shipped: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "late.yaml"

    def slow_fit(config: AVDMConfig, *args: object, **kwargs: object) -> FitResult:
        out.write_text("written by someone else meanwhile\n")
        return FitResult(decoder=config.decoder, peers=PeersConfig(), points=[], paper_rms_rel_error=0.0)

    monkeypatch.setattr(fit, "fit_for_eye", slow_fit)
    assert main(["fit", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_text() == "written by someone else meanwhile\n"


def test_that_no_peers_and_peers_out_conflict(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["fit", "--out", str(tmp_path / "a.yaml"), "--no-peers", "--peers-out", str(tmp_path / "p.yaml")])
    assert info.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_that_only_saturation_refits_the_correction_alone_and_refuses_a_shipped_config_without_force(
    shipped: Path, fits: list[bool], capsys: pytest.CaptureFixture[str]
) -> None:
    target = shipped / "avdm.yaml"
    before = target.read_bytes()
    argv = ["fit", "--config", str(target), "--only", "saturation", "--quick", "--out", str(target)]
    _refused(argv, capsys, fits, "shipped config")
    assert target.read_bytes() == before
    assert main([*argv, "--force"]) == 0
    assert fits == []  # the grating fits were not run
    old, new = AVDMConfig.from_yaml(CONFIGS / "avdm.yaml"), AVDMConfig.from_yaml(target)
    assert old.decoder.multiscale is not None and new.decoder.multiscale is not None
    assert len(new.decoder.multiscale.saturation) == len(new.decoder.multiscale.tables) == 3
    assert new.decoder.multiscale.tables == old.decoder.multiscale.tables  # every other fit kept
    assert new.decoder.table == old.decoder.table and (new.decoder.a, new.decoder.b) == (old.decoder.a, old.decoder.b)
    text = target.read_text()
    assert (
        "# The multiscale tables' correction for natural textures fitted by: avdm-uav fit" in text
    )  # (the command from sys.argv)


def test_that_only_saturation_refuses_a_new_eye_and_a_config_without_tables(
    tmp_path: Path, fits: list[bool], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "a.yaml"
    assert main(["fit", "--only", "saturation", "--frame-rate-hz", "30", "--out", str(out)]) == 2
    assert "--frame-rate-hz" in capsys.readouterr().err
    bare = tmp_path / "bare.yaml"
    bare.write_text("rows: 66\n")
    assert main(["fit", "--config", str(bare), "--only", "saturation", "--out", str(out)]) == 2
    assert "fitted multiscale tables" in capsys.readouterr().err
    assert not out.exists() and fits == []


def test_that_no_saturation_fits_without_the_correction(tmp_path: Path, fits: list[bool]) -> None:
    assert main(["fit", "--out", str(tmp_path / "a.yaml")]) == 0
    assert main(["fit", "--no-saturation", "--out", str(tmp_path / "b.yaml")]) == 0
    assert len(fits) == 2 and [s.saturation for s in SPECS] == [True, False]
