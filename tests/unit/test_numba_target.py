"""Every numba kernel is compiled for one CPU model where the host can run it
(``avdm_common/numba_target.py``): LLVM's choices for the host's own model change float bits
(the renderer's grating frames differed between an Intel and an AMD AVX2 machine)."""

from __future__ import annotations

import os

import numba
import pytest

from avdm_common import numba_target
from avdm_common.numba_target import TARGET_CPU, TARGET_FLAGS, host_flags, pin


def test_that_an_avx2_host_is_pinned_to_the_target_and_a_user_choice_wins(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(numba_target.platform, "machine", lambda: "x86_64")
    env: dict[str, str] = {}
    assert pin(env, TARGET_FLAGS | {"sse2", "avx512f"}) == TARGET_CPU
    assert env == {"NUMBA_CPU_NAME": TARGET_CPU}
    mine = {"NUMBA_CPU_NAME": "generic"}
    assert pin(mine, TARGET_FLAGS) == "generic" and mine == {"NUMBA_CPU_NAME": "generic"}


def test_that_a_host_that_cannot_run_the_target_keeps_its_own_model(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(numba_target.platform, "machine", lambda: "x86_64")
    env: dict[str, str] = {}
    assert pin(env, TARGET_FLAGS - {"avx2"}) is None and env == {}  # an older x86-64
    monkeypatch.setattr(numba_target.platform, "machine", lambda: "aarch64")
    assert pin(env, TARGET_FLAGS) is None and env == {}


def test_that_the_flags_are_read_from_cpuinfo(tmp_path) -> None:  # type: ignore[no-untyped-def]
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx2 fma\nbugs\t\t: x\n\nprocessor\t: 1\nflags\t\t: other\n")
    assert host_flags(info) == frozenset({"fpu", "sse2", "avx2", "fma"})
    assert host_flags(tmp_path / "missing") == frozenset()


def test_that_this_process_compiles_for_the_pinned_model() -> None:
    # the project's packages were imported before numba, so numba read the pin
    assert os.environ.get("NUMBA_CPU_NAME") == numba.config.CPU_NAME
    if os.environ.get("NUMBA_CPU_NAME") is None:
        pytest.skip("this host keeps its own model (no AVX2 generation)")
