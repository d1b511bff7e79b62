"""`colcon build` (colcon from PyPI, pinned in requirements.txt) builds every SALT-ROS Python package in a
fresh workspace, and each node's executable lands where `ros2 run <package> <node>` looks for it:
install/<package>/lib/<package>/<node>, running the colcon-installed copy of the node's main().

The workspace links src/'s ament_python packages only: the interface packages salt_msgs and tf2_msgs
(ament_cmake + rosidl, ~100 s under colcon here) are taken from the venv, where scripts/setup.sh built
them: the venv is the ROS prefix (AMENT_PREFIX_PATH / CMAKE_PREFIX_PATH), as in setup.sh."""

import ast
import json
import os
import re
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)
COLCON = Path(sys.executable).parent / "colcon"
INTERFACES = {"salt_msgs", "tf2_msgs"}  # ament_cmake, prebuilt in the venv
PURELIB = f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"

# `ros2 run <package> <executable>`: one executable per node, named as the node (graph.py's NodeSpec names).
NODES = {
    "salt_aggregation": {"odometry": "salt_aggregation.odometry_node",
                         "superframe": "salt_aggregation.superframe_node"},
    "salt_alignment": {"pseudo_camera": "salt_alignment.pseudo_camera_node"},
    "salt_ground": {"ground_split": "salt_ground.ground_split_node",
                    "ground_cluster": "salt_ground.ground_cluster_node"},
    "salt_segmentation": {"segmentation": "salt_segmentation.segmentation_node",
                          "baseline_labeler": "salt_segmentation.baseline_node"},
    "salt_bringup": {"player": "salt_bringup.player_node", "writer": "salt_bringup.writer_node"},
}


# import name -> distribution name, where they differ; the ROS packages (package.xml's side) are not on PyPI here
DISTRIBUTIONS = {"cv2": "opencv-python-headless", "yaml": "pyyaml", "sklearn": "scikit-learn",
                 "skfuzzy": "scikit-fuzzy", "kiss_icp": "kiss-icp", "hydra": "hydra-core"}
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "geometry_msgs", "sensor_msgs",
                "nav_msgs", "tf2_msgs", "salt_msgs"}


def python_packages() -> list[str]:
    names = []
    for manifest in sorted(ROOT.glob("src/*/package.xml")):
        build_type = ET.parse(manifest).getroot().findtext("export/build_type")
        if build_type == "ament_python":
            names.append(manifest.parent.name)
    return names


def colcon_env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(PATH=f"{VENV / 'bin'}{os.pathsep}{env.get('PATH', '')}", AMENT_PREFIX_PATH=str(VENV),
               CMAKE_PREFIX_PATH=str(VENV), COLCON_HOME=str(tmp / "colcon_home"))  # no user defaults / mixins
    env.pop("COLCON_DEFAULTS_FILE", None)
    return env


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """A fresh workspace whose src/ links the ament_python packages; built once by colcon."""
    assert COLCON.exists(), f"{COLCON} missing: ./scripts/setup.sh installs colcon (requirements.txt)"
    ws = tmp_path_factory.mktemp("colcon_ws")
    (ws / "src").mkdir()
    for name in python_packages():
        (ws / "src" / name).symlink_to(ROOT / "src" / name, target_is_directory=True)
    build = subprocess.run(
        [str(COLCON), "build", "--base-paths", "src", "--parallel-workers", "2",
         "--event-handlers", "console_direct-", "console_cohesion+"],
        cwd=ws, env=colcon_env(ws), capture_output=True, text=True, timeout=420)
    (ws / "colcon_build.txt").write_text(build.stdout + build.stderr)
    assert build.returncode == 0, f"colcon build failed:\n{build.stdout[-6000:]}\n{build.stderr[-3000:]}"
    return ws


def test_every_graph_node_has_an_entry_point():
    """Every node the graphs run (salt_bringup.graph's NodeSpecs) has a console script named as the node,
    in its own package's pyproject.toml, running its module's main(); NODES above lists them all."""
    from salt_bringup import graph

    specs = {v for v in vars(graph).values() if isinstance(v, graph.NodeSpec)}
    assert specs
    for spec in specs:
        package = spec.module.split(".")[0]
        scripts = tomllib.loads((ROOT / "src" / package / "pyproject.toml").read_text())["project"]["scripts"]
        assert scripts.get(spec.name) == f"{spec.module}:main", (package, spec.name, scripts)
        assert NODES[package][spec.name] == spec.module, spec


def imported_modules(package: str) -> tuple[set[str], set[str]]:
    """(top-level modules the package's code imports, salt_* packages its code names as 'salt_x.module')."""
    imported, named = set(), set()
    for path in (ROOT / "src" / package / package).rglob("*.py"):
        text = path.read_text()
        named |= set(re.findall(r"[\"'](salt_[a-z]+)\.[a-z_]+", text))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    return imported - set(sys.stdlib_module_names) - {package}, named - {package}


def test_declared_dependencies_match_imports():
    """pyproject.toml declares the salt_* and PyPI packages the code imports (optional extras count), and
    package.xml the ROS packages; nothing declared is unused (salt_bringup also runs modules by name)."""
    for package in python_packages():
        imported, named = imported_modules(package)
        project = tomllib.loads((ROOT / "src" / package / "pyproject.toml").read_text())["project"]
        declared = set(project.get("dependencies", []))
        declared |= {d for extra in project.get("optional-dependencies", {}).values() for d in extra}
        wanted = {DISTRIBUTIONS.get(m, m) for m in imported - ROS_PACKAGES}
        assert wanted <= declared, f"{package}: imports {sorted(wanted - declared)}, not in pyproject.toml"
        assert declared <= wanted | named, f"{package}: declares {sorted(declared - wanted - named)}, unused"
        manifest = ET.parse(ROOT / "src" / package / "package.xml").getroot()
        exec_deps = {e.text for e in manifest.findall("exec_depend")}
        ros_wanted = (imported & ROS_PACKAGES) | {m for m in imported | named if m.startswith("salt_")}
        assert exec_deps == ros_wanted, f"{package}: package.xml {sorted(exec_deps)} != {sorted(ros_wanted)}"


def test_every_package_is_a_ros_package():
    """package.xml (format 3) in every package under src/, named as its folder; the Python ones build as
    ament_python and depend (exec_depend) on every salt_* package their pyproject.toml declares."""
    manifests = sorted(ROOT.glob("src/*/package.xml"))
    assert {m.parent.name for m in manifests} == {p.name for p in (ROOT / "src").iterdir() if p.is_dir()}
    for manifest in manifests:
        root = ET.parse(manifest).getroot()
        assert root.get("format") == "3" and root.findtext("name") == manifest.parent.name, manifest
        if manifest.parent.name in INTERFACES:
            continue
        assert root.findtext("export/build_type") == "ament_python", manifest
        project = tomllib.loads((manifest.parent / "pyproject.toml").read_text())["project"]
        salt_deps = {d for d in project.get("dependencies", []) if d.startswith("salt_")}
        exec_deps = {e.text for e in root.findall("exec_depend")}
        assert salt_deps <= exec_deps, f"{manifest}: {salt_deps - exec_deps} not in <exec_depend>"


def test_colcon_builds_every_package(workspace):
    listed = subprocess.run([str(COLCON), "list", "--base-paths", "src"], cwd=workspace, env=colcon_env(workspace),
                            capture_output=True, text=True, timeout=120)
    assert listed.returncode == 0, listed.stderr
    types = dict(line.split("\t")[0::2] for line in listed.stdout.splitlines() if line.strip())
    assert types == {name: "(ros.ament_python)" for name in python_packages()}, types
    log = (workspace / "colcon_build.txt").read_text()
    for name in python_packages():
        assert f"Finished <<< {name}" in log, name
        prefix = workspace / "install" / name
        assert (prefix / "share" / name / "package.xml").is_file(), name
        assert (prefix / "share/ament_index/resource_index/packages" / name).is_file(), name
        assert (prefix / PURELIB / name / "__init__.py").is_file(), name


def test_each_node_has_a_ros2_run_executable(workspace):
    """install/<pkg>/lib/<pkg>/<node> exists, is executable, and runs the colcon-installed <node module>.main
    (resolved through the installed entry point, as the script itself does)."""
    site = [str(workspace / "install" / name / PURELIB) for name in python_packages()]
    for package, nodes in NODES.items():
        for executable in nodes:
            script = workspace / "install" / package / "lib" / package / executable
            assert script.is_file() and os.access(script, os.X_OK), script
            assert f"'console_scripts','{executable}'" in script.read_text(), script
    probe = (
        "import importlib.metadata as md, inspect, json, sys\n"
        "nodes = json.loads(sys.argv[1]); found = {}\n"
        "for package, executables in nodes.items():\n"
        "    eps = {e.name: e for e in md.distribution(package).entry_points if e.group == 'console_scripts'}\n"
        "    for executable in executables:\n"
        "        main = eps[executable].load()\n"
        "        found[executable] = [main.__module__, inspect.getfile(main)]\n"
        "print(json.dumps(found))\n")
    env = colcon_env(workspace)
    env["PYTHONPATH"] = os.pathsep.join(site + [env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", probe, json.dumps(NODES)], env=env, capture_output=True,
                         text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-3000:]
    found = json.loads(out.stdout.strip().splitlines()[-1])
    for package, nodes in NODES.items():
        for executable, module in nodes.items():
            assert found[executable][0] == module, (executable, found[executable])
            assert Path(found[executable][1]).is_relative_to(workspace / "install" / package), found[executable]


def test_salt_console_scripts_are_kept(workspace):
    """The salt-* console scripts stay beside the node executables (the venv gets them from setup.sh)."""
    for package in ("salt_aggregation", "salt_ground", "salt_segmentation", "salt_bringup"):
        scripts = tomllib.loads((ROOT / "src" / package / "pyproject.toml").read_text())["project"]["scripts"]
        for name in scripts:
            if name.startswith("salt"):
                assert (workspace / "install" / package / "lib" / package / name).is_file(), name
