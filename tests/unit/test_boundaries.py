"""Two sides and a neutral middle: the vehicle never loads the companion, the companion never
loads the simulator, and ``avdm_common`` loads neither."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
COMPANION_CORE = ("avdm_uav.model", "avdm_uav.detectors", "avdm_uav.control", "avdm_uav.companion", "avdm_uav.recording",
                  "avdm_uav.flightlog")  # fmt: skip
SIMULATOR_USERS = {
    "avdm_uav.commands.sitl", "avdm_uav.commands.compare", "avdm_uav.commands.simflight",
    "avdm_uav.commands.textures", "avdm_uav.experiments.textures",  # the texture sweep renders with the simulator's camera
}  # fmt: skip


def _loaded_after(code: str) -> set[str]:
    """The modules (and top-level packages) a fresh interpreter has loaded after ``code``."""
    script = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    r = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return set(json.loads(r.stdout.strip().splitlines()[-1]))


def _imports(path: Path) -> set[str]:
    """Every module a source file imports, at any depth of the file (functions included)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


def _modules(package: str) -> dict[str, Path]:
    root = REPO / package
    return {".".join(p.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__"): p for p in root.rglob("*.py")}


def _imports_package(imports: set[str], package: str) -> bool:
    return any(m == package or m.startswith(package + ".") for m in imports)


def test_that_the_vehicle_process_loads_nothing_of_the_companion() -> None:
    loaded = _loaded_after("import sim_bridge.cli, sim_bridge.serve")
    assert "sim_bridge.serve" in loaded and "jsbsim" in loaded  # the check sees what it should
    assert not [m for m in loaded if m.startswith(COMPANION_CORE)]
    assert not [m for m in loaded if m == "avdm_uav" or m.startswith("avdm_uav.")]


def test_that_the_launcher_loads_neither_jsbsim_nor_the_simulator_even_for_a_scenario_file() -> None:
    scenario = REPO / "configs" / "scenarios" / "grating_hills.yaml"
    loaded = _loaded_after(f"import avdm_uav.cli, avdm_uav.commands.fly\nfrom avdm_uav.settings import load_settings\n"
                           f"print(load_settings({str(scenario)!r}).settings.camera)")  # fmt: skip
    assert "avdm_uav.commands.fly" in loaded and "avdm_uav.model" in loaded
    assert "jsbsim" not in loaded
    assert not [m for m in loaded if m == "sim_bridge" or m.startswith("sim_bridge.")]


@pytest.mark.parametrize("package", ["sim_bridge", "avdm_common"])
def test_that_no_vehicle_or_shared_module_imports_the_companion(package: str) -> None:
    offenders = {name for name, path in _modules(package).items() if _imports_package(_imports(path), "avdm_uav")}
    assert not offenders


def test_that_the_shared_package_imports_neither_side() -> None:
    offenders = {name for name, path in _modules("avdm_common").items() if _imports_package(_imports(path), "sim_bridge")}
    assert not offenders


def test_that_only_the_commands_that_run_the_simulator_import_it() -> None:
    users = {name for name, path in _modules("avdm_uav").items() if _imports_package(_imports(path), "sim_bridge")}
    assert users <= SIMULATOR_USERS and "avdm_uav.commands.simflight" in users


def test_that_the_ast_scan_finds_imports_inside_functions(tmp_path: Path) -> None:
    p = tmp_path / "m.py"
    p.write_text("def f():\n    from sim_bridge.world import SimWorld\n    import avdm_uav.model\n")
    assert _imports(p) == {"sim_bridge.world", "avdm_uav.model"}
