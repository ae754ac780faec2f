"""``--version`` on both commands: the package's version, then the libraries a user debugging
a flight needs (pymavlink, MAVSDK, JSBSim, numba ...), from the installed metadata."""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from avdm_common import versions
from avdm_uav.cli import main as uav_main
from sim_bridge.cli import main as sim_main

BIN = Path(sys.executable).parent


def _installed(name: str) -> str:
    try:
        return f"{name} {metadata.version(name)}"
    except metadata.PackageNotFoundError:
        return f"{name} not installed"


@pytest.mark.parametrize(("main", "prog"), [(uav_main, "avdm-uav"), (sim_main, "avdm-sim")])
def test_that_version_prints_the_package_and_the_flight_libraries_on_two_lines(
    main: object, prog: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])  # type: ignore[operator]
    out = capsys.readouterr()
    assert info.value.code == 0 and out.err == ""
    first, second = out.out.strip().splitlines()
    assert first == f"{prog} {metadata.version('avdm-uav')}"
    assert second.startswith(f"Python {platform.python_version()}, ")
    for name in ("pymavlink", "mavsdk", "jsbsim", "numba", "numpy", "pyserial"):
        assert _installed(name) in second.split(", "), second


def test_that_a_library_that_is_not_installed_is_named_as_such(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(versions, "LIBRARIES", ("pymavlink", "no-such-library-here"))
    second = versions.version_text("avdm-uav").splitlines()[1]
    assert second.endswith(f"pymavlink {metadata.version('pymavlink')}, no-such-library-here not installed")


def test_that_the_installed_commands_answer_version_without_loading_the_heavy_libraries() -> None:
    for prog in ("avdm-uav", "avdm-sim"):
        r = subprocess.run([str(BIN / prog), "--version"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and r.stdout.startswith(f"{prog} {metadata.version('avdm-uav')}\nPython "), r
    code = ("import sys\nfrom avdm_uav.cli import main\ntry:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
            "import json\nprint(json.dumps(sorted(sys.modules)))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    loaded = set(json.loads(r.stdout.strip().splitlines()[-1]))
    assert not loaded & {"numba", "jsbsim", "mavsdk", "pymavlink", "cv2"}, loaded & {"numba", "jsbsim", "mavsdk"}
