"""Bad command-line values: one line on stderr naming the option and its range, exit code 2,
before any work (issue #11 item 12)."""

from __future__ import annotations

from pathlib import Path

import pytest

from avdm_uav.cli import main
from tests.conftest import CONFIGS


def _usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.parametrize(
    ("argv", "option", "needle"),
    [
        (["replay", "x.mcap", "--out", "o", "--fov-deg", "1e9"], "--fov-deg", "(0, 360] deg"),
        (["replay", "x.mcap", "--out", "o", "--fov-deg", "nan"], "--fov-deg", "(0, 360] deg"),
        (["replay", "x.mcap", "--out", "o", "--fov-deg", "-5"], "--fov-deg", "(0, 360] deg"),
        (["replay", "x.mcap", "--out", "o", "--pixel-pitch-deg", "inf"], "--pixel-pitch-deg", "(0, 30] deg"),
        (["replay", "x.mcap", "--out", "o", "--rate", "0"], "--rate", "(0, 10000] Hz"),
        (["replay", "x.mcap", "--out", "o", "--rate=-inf"], "--rate", "(0, 10000] Hz"),
        (["replay", "x.mcap", "--out", "o", "--roi-rows", "3"], "--roi-rows", "[8, 65535]"),
        (["bench", "--seconds", "nan"], "--seconds", "(0, 3600] s"),
        (["bench", "--seconds", "0"], "--seconds", "(0, 3600] s"),
        (["bench", "--sizes", "100000x100000"], "--sizes", "at most 2073600 pixels"),
        (["bench", "--sizes", "4000x4000"], "--sizes", "at most 2073600 pixels"),
        (["bench", "--sizes", "60x4"], "--sizes", "height 8..4096"),
        (["bench", "--sizes", "big"], "--sizes", "320x240"),
        (["fly", "--connect", "udpin:127.0.0.1:1", "--camera", "x", "--rate", "nan"], "--rate", "(0, 1000] Hz"),
        (["fly", "--connect", "udpin:127.0.0.1:1", "--camera", "x", "--duration", "1e308"], "--duration", "s"),
        (["fly", "--connect", "udpin:127.0.0.1:1", "--camera", "x", "--connect-timeout", "inf"], "--connect-timeout", "s"),
        (["fly", "--connect", "udpin:127.0.0.1:1", "--camera", "x", "--cruise-m-s", "-1"], "--cruise-m-s", "[0, 20] m/s"),
        (["fly", "--connect", "udpin:127.0.0.1:1", "--camera", "x", "--course-deg", "nan"], "--course-deg", "finite"),
        (["sitl", "s.yaml", "--out", "o", "--duration", "1e9"], "--duration", "(0, 86400] s"),
        (["sitl", "s.yaml", "--out", "o", "--speed", "nan"], "--speed", "(0, 100]"),
        (["fit", "--frame-rate-hz", "nan"], "--frame-rate-hz", "Hz"),
        (["compare", "s.yaml", "--out", "o", "--jobs", "0"], "--jobs", "[1, 256]"),
        (["compare", "s.yaml", "--out", "o", "--scheduler", "nohost"], "--scheduler", "tcp://host:8786"),
        (["compare", "s.yaml", "--out", "o", "--scheduler", "tcp://h:99999"], "--scheduler", "tcp://host:8786"),
        (["compare", "s.yaml", "--out", "o", "--scheduler", "udp://h:1"], "--scheduler", "tcp://host:8786"),
        (["compare", "s.yaml", "--out", "o", "--seeds", "0-999999999"], "--seeds", "at most 100000 seeds"),
        (["compare", "s.yaml", "--out", "o", "--seeds", "-3"], "--seeds", "0-19 or 0,3,7"),
    ],
)
def test_that_a_bad_number_is_a_one_line_usage_error_naming_the_option_and_range(
    argv: list[str], option: str, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _usage_error(argv, capsys)
    assert err.startswith(f"avdm-uav {argv[0]}: error: argument {option}")
    assert needle in err
    assert repr(argv[-1].split("=")[-1]) in err  # the value given


def test_that_a_missing_option_is_also_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    err = _usage_error(["replay", "x.mcap"], capsys)
    assert "--out" in err and "avdm-uav replay --help" in err


def test_that_good_numbers_parse() -> None:
    from avdm_uav.cli import build_parser

    args = build_parser().parse_args(["replay", "x", "--out", "o", "--fov-deg", "120", "--rate", "30", "--roi-rows", "8"])
    assert (args.fov_deg, args.rate, args.roi_rows) == (120.0, 30.0, 8)
    args = build_parser().parse_args(["bench", "--sizes", "1920x1080", "60x66", "--seconds", "0.5"])
    assert args.sizes == [(1080, 1920), (66, 60)] and args.seconds == 0.5


@pytest.mark.parametrize(("seconds", "sizes"), [(float("nan"), ((66, 60),)), (1.0, ((100_000, 100_000),)), (1.0, ((4, 60),))])
def test_that_bench_run_refuses_what_would_hang_or_exhaust_memory(seconds: float, sizes: tuple[tuple[int, int], ...]) -> None:
    from avdm_common.errors import ConfigError
    from avdm_uav.commands import bench

    with pytest.raises(ConfigError, match=r"bench: (seconds|size)"):
        bench.run(sizes, None, seconds)


@pytest.mark.parametrize("value", ["30", "30=", "=a.yaml", "nan=a.yaml", "0=a.yaml", "30=a.yaml,x"])
def test_that_bad_rate_configs_are_one_line(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    err = _usage_error(["gratings", "--out", "o", "--rates", value], capsys)
    assert err.startswith("avdm-uav gratings: error: argument --rates") and "RATE_HZ=CONFIG.yaml" in err


def test_that_a_rate_config_for_another_rate_is_refused_before_any_work(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from avdm_uav.cli import build_parser

    args = build_parser().parse_args(["gratings", "--out", str(tmp_path / "o"), "--rates", "30=configs/avdm.yaml,60=b.yaml"])
    assert args.rates == {30.0: Path("configs/avdm.yaml"), 60.0: Path("b.yaml")}
    assert main(["gratings", "--out", str(tmp_path / "o"), "--rates", f"30={CONFIGS / 'avdm.yaml'}"]) == 2
    err = capsys.readouterr().err
    assert "runs at 200 Hz" in err and "--frame-rate-hz 30" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_that_compare_refuses_jobs_with_a_scheduler_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["compare", str(CONFIGS / "scenarios" / "flat.yaml"), "--out", "o", "--jobs", "4", "--scheduler", "tcp://h:8786"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("avdm-uav compare: error: --jobs") and len(err.strip().splitlines()) == 1
