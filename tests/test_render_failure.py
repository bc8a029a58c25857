"""Without a usable Vulkan device the render check and the env say in one line why and what fixes it on this machine
(envs/vulkan_driver.py); SAPIEN's per-mesh log lines while an object loads become one warning (envs/sapien_log.py)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from articulated_goal.envs import vulkan_driver
from articulated_goal.envs.assets.procedural import ensure_instance

ROOT = Path(__file__).resolve().parents[1]
NO_DRIVER = {**os.environ, "VK_ICD_FILENAMES": "/nonexistent/lvp_icd.json"}


def _run(args: list[str], env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def test_render_check_names_the_cause_and_the_fix_in_one_line():
    done = _run(["-m", "articulated_goal.envs.render_check"], NO_DRIVER)
    assert done.returncode == 1, done
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "VK_ICD_FILENAMES names /nonexistent/lvp_icd.json, which does not exist" in lines[0]
    assert "Fix: unset VK_ICD_FILENAMES" in lines[0] and "articulated-goal-render-check" in lines[0]


ENV_SCRIPT = r"""
import gymnasium as gym, articulated_goal
for _ in range(2):  # a second env after a failed one used to crash the interpreter at exit
    try:
        gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], camera_resolution=(80, 60)).reset()
    except RuntimeError as exc:
        print(type(exc).__name__, exc, exc.__cause__, exc.__suppress_context__)
"""


def test_the_env_raises_the_same_one_line_message_and_does_not_crash():
    for _ in range(3):  # the crash at exit came one run in two or three
        done = _run(["-c", ENV_SCRIPT], NO_DRIVER)
        assert done.returncode == 0, (done.returncode, done.stderr[-2000:])  # -11: a segfault
        lines = done.stdout.strip().splitlines()
        assert len(lines) == 2 and lines[0] == lines[1], done.stdout
        assert lines[0].startswith("RenderDeviceError SAPIEN cannot render: VK_ICD_FILENAMES names")
        assert lines[0].endswith("None True")  # SAPIEN's bare error is not chained under it


def _release(tmp_path: Path, text: str) -> dict:
    path = tmp_path / "os-release"
    path.write_text(text)
    return vulkan_driver.os_release(path)


APT_LINE = "`apt-get install mesa-vulkan-drivers libvulkan1`"


@pytest.mark.parametrize(
    "text, kind, shown",
    [
        ('ID=debian\nVERSION_ID="12"\nVERSION_CODENAME=bookworm\n', "debian12", "adds bookworm-backports"),
        ('ID=debian\nVERSION_ID="13"\nVERSION_CODENAME=trixie\n', "apt", APT_LINE),
        ('ID=ubuntu\nVERSION_ID="24.10"\n', "apt", APT_LINE),
        ('ID=ubuntu\nVERSION_ID="24.04"\n', "other", "set VK_ICD_FILENAMES to its lvp_icd.*.json"),
        ("ID=fedora\nVERSION_ID=40\n", "other", "set VK_ICD_FILENAMES to its lvp_icd.*.json"),
    ],
)
def test_the_fix_shown_is_the_one_for_the_distro(tmp_path, text, kind, shown):
    release = _release(tmp_path, text)
    assert vulkan_driver.distro(release) == kind
    assert shown in vulkan_driver.fix(release)
    message = str(vulkan_driver.render_failure(RuntimeError("failed to find a rendering device"), release))
    assert shown in message and "\n" not in message


def test_the_installer_adds_backports_on_the_systems_own_debian_source(tmp_path, monkeypatch):
    apt = tmp_path / "apt"
    (apt / "sources.list.d").mkdir(parents=True)
    (apt / "sources.list.d" / "debian.sources").write_text(
        "Types: deb\nURIs: http://mirror.example/debian\nSuites: bookworm bookworm-updates\nComponents: main\n"
        "Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg\n"
    )
    bookworm = _release(tmp_path, 'ID=debian\nVERSION_ID="12"\nVERSION_CODENAME=bookworm\n')
    monkeypatch.setattr(shutil, "which", lambda name: f"/usr/bin/{name}")
    source, commands = vulkan_driver.install_plan(bookworm, apt)
    assert source == (
        "Types: deb\nURIs: http://mirror.example/debian\nSuites: bookworm-backports\n"
        "Components: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n"
    )
    assert commands[-1] == [
        "apt-get",
        "install",
        "-y",
        "-qq",
        "-t",
        "bookworm-backports",
        "mesa-vulkan-drivers",
        "libvulkan1",
    ]
    (apt / "sources.list").write_text("deb http://mirror.example/debian bookworm-backports main\n")
    assert vulkan_driver.install_plan(bookworm, apt)[0] is None  # the suite is there already
    with pytest.raises(RuntimeError, match="not a system this installer knows: install a GPU driver"):
        vulkan_driver.install_plan(_release(tmp_path, "ID=fedora\n"), apt)


def test_the_installer_dry_run_prints_the_commands(tmp_path, capsys):
    release = _release(tmp_path, 'ID=debian\nVERSION_ID="13"\n')
    if shutil.which("apt-get") is None:
        pytest.skip("no apt-get here")
    vulkan_driver.install(dry_run=True, release=release, apt=tmp_path)
    assert capsys.readouterr().out.splitlines() == [
        "apt-get update -qq",
        "apt-get install -y -qq mesa-vulkan-drivers libvulkan1",
    ]


# A mesh PhysX cannot cook: three vertices closer than its tolerance ("Less than four valid vertices").
SLIVER = "v 1e-6 -1e-6 6e-6\nv 1e-6 -5e-6 3e-6\nv 1.3e-5 9e-6 -7e-6\nf 1 2 3\n"
LOAD_SCRIPT = r"""
import sys
from articulated_goal.envs.assets.loader import read_instance
from articulated_goal.envs.scene import ArticulatedScene
scene = ArticulatedScene(lights=False)
for _ in range(3):
    scene.load(read_instance(sys.argv[1]), 0.0)
print("after the loads", file=sys.stderr)
"""


def test_sapien_mesh_warnings_become_one_line_per_object(tmp_path):
    folder = tmp_path / "1"
    shutil.copytree(ensure_instance("Laptop", 0, root=tmp_path / "procedural"), folder)
    (folder / "textured_objs" / "sliver.obj").write_text(SLIVER)
    urdf = folder / "mobility.urdf"
    urdf.write_text(
        urdf.read_text().replace(
            "</collision>",
            '</collision><collision><geometry><mesh filename="textured_objs/sliver.obj"/></geometry></collision>',
            1,
        )
    )
    done = _run(["-c", LOAD_SCRIPT, str(folder)])
    assert done.returncode == 0, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 2 and lines[1] == "after the loads", done.stderr  # once, though it loaded three times
    assert lines[0].startswith(f"{urdf}: SAPIEN logged 1 warning while loading it: ConvexHullLib::cleanupVertices")
    assert "[critical]" not in done.stderr
