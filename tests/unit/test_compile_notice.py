"""The word while numba compiles: said once when kernels compile, never when they come from
numba's cache, and only by the commands that start with a compile."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numba as nb
import pytest

from avdm_common.jitnotice import NOTICE, compile_notice
from avdm_uav import cli

REPO = Path(__file__).resolve().parents[2]


def _fresh_kernel():  # a function numba has never seen: calling it compiles (no cache)
    @nb.njit(cache=False)
    def twice(x):  # pragma: no cover - compiled
        return 2 * x

    return twice


def test_that_the_notice_is_said_once_however_many_kernels_compile() -> None:
    said: list[str] = []
    with compile_notice(said.append):
        kernel = _fresh_kernel()
        assert kernel(2) == 4 and kernel(2.5) == 5.0  # two signatures, two compilations
        _fresh_kernel()(3)
    assert said == [NOTICE]
    _fresh_kernel()(1)  # outside the block: nothing listens any more
    assert said == [NOTICE]


@pytest.mark.slow  # two interpreters importing numba: 3-8 s on a loaded machine
def test_that_a_cached_kernel_says_nothing_the_second_time(tmp_path: Path) -> None:
    (tmp_path / "kern.py").write_text(textwrap.dedent("""
        import numba as nb

        @nb.njit(cache=True)
        def cube(x):
            return x * x * x
    """))  # fmt: skip
    code = "from avdm_common.jitnotice import compile_notice\nimport kern\nwith compile_notice():\n    print(kern.cube(3))"
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}", "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120) for _ in range(2)]
    assert [r.stdout.strip() for r in runs] == ["27", "27"], [r.stderr for r in runs]
    assert runs[0].stderr.strip().splitlines() == [NOTICE]  # compiled, then cached
    assert NOTICE not in runs[1].stderr  # loaded from the cache: no word


@pytest.mark.parametrize(("command", "said"), [("bench", True), ("sitl", True), ("fly", True), ("compare", False)])
def test_that_the_commands_that_start_with_a_compile_say_so_on_stderr(
    command: str, said: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    def run(_args: argparse.Namespace) -> int:
        return int(_fresh_kernel()(0))

    assert cli._run(argparse.Namespace(command=command, func=run)) == 0
    err = capsys.readouterr().err
    assert (NOTICE in err) is said and err.count(NOTICE) <= 1
