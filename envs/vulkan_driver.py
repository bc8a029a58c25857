"""The Vulkan driver SAPIEN renders with: why rendering fails on this machine, and the installer of a CPU driver.

    articulated-goal-install-vulkan-driver             # Debian 12, 13, Ubuntu 24.10+: Mesa's lavapipe from apt
    articulated-goal-install-vulkan-driver --dry-run   # the commands, run nothing

SAPIEN 3 renders through Vulkan. Without a GPU the driver is Mesa's lavapipe, which works from Mesa 24.3 on (SAPIEN
needs ``VK_KHR_external_semaphore_fd``; older versions fail with ``ErrorFeatureNotPresent``). Debian 12 ships Mesa
22.3 and its ``bookworm-backports`` suite Mesa 25, so on Debian 12 the installer adds that suite to the system's own
Debian apt source (same URI, same keyring) and installs ``mesa-vulkan-drivers`` and ``libvulkan1`` from it; Debian 13
and Ubuntu 24.10+ ship Mesa >= 24.3 in their main suites. Elsewhere it prints what to install and exits 1.

:func:`render_failure` turns SAPIEN's error into one line naming the cause and the fix for this machine (its distro
read from ``/etc/os-release``): what ``articulated-goal-render-check`` prints and the env raises when it cannot
render (``envs/scene.py``).
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

logger = logging.getLogger(__name__)

INSTALLER = "articulated-goal-install-vulkan-driver"
PACKAGES = ("mesa-vulkan-drivers", "libvulkan1")
MESA_MIN = "24.3"  # the first Mesa whose lavapipe has VK_KHR_external_semaphore_fd
ICD_ENV = ("VK_ICD_FILENAMES", "VK_DRIVER_FILES")  # the Vulkan loader's variables naming driver manifests
ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")  # where the loader looks when neither is set
OS_RELEASE = Path("/etc/os-release")
APT_SOURCES = Path("/etc/apt")
BACKPORTS_FILE = "sources.list.d/articulated-goal-backports.sources"
# SAPIEN's messages when it finds no device, or one it cannot use (vk:: errors of the device's creation)
_RENDER_ERRORS = re.compile(
    r"rendering device|ErrorFeatureNotPresent|ErrorIncompatibleDriver|"
    r"ErrorInitializationFailed|ErrorExtensionNotPresent|vulkan",
    re.IGNORECASE,
)


class RenderDeviceError(RuntimeError):
    """SAPIEN cannot render on this machine; the message names the cause and the fix."""


# ------------------------------------------------------------------------------------------------ this machine
def os_release(path: Path = OS_RELEASE) -> dict[str, str]:
    """The fields of ``/etc/os-release`` (empty when it is missing)."""
    try:
        text = path.read_text()
    except OSError:
        return {}
    fields = {}
    for line in text.splitlines():
        key, sep, value = line.partition("=")
        if sep and key.strip() and not key.startswith("#"):
            fields[key.strip()] = value.strip().strip("\"'")
    return fields


def distro(release: dict[str, str]) -> str:
    """``"debian12"`` (Mesa >= 24.3 only in bookworm-backports), ``"apt"`` (Debian 13+, testing, sid or Ubuntu
    24.10+: in the main suite) or ``"other"``."""
    name, version = release.get("ID", ""), _version(release.get("VERSION_ID", ""))
    if name == "debian" and (release.get("VERSION_CODENAME") == "bookworm" or version[:1] == (12,)):
        return "debian12"
    if (name == "debian" and (version >= (13,) or not version)) or (name == "ubuntu" and version >= (24, 10)):
        return "apt"  # Debian testing and sid have no VERSION_ID
    return "other"


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.findall(r"\d+", text)[:2])


def fix(release: dict[str, str]) -> str:
    """What to do on a machine of this distro, in one sentence."""
    kind = distro(release)
    if kind == "debian12":
        return (
            f"run `{INSTALLER}` as root or with sudo (Debian 12: it adds bookworm-backports to the system's "
            f"Debian apt source and installs {' '.join(PACKAGES)} from it, Mesa >= {MESA_MIN} lavapipe)"
        )
    if kind == "apt":
        return f"run `{INSTALLER}` as root or with sudo (`apt-get install {' '.join(PACKAGES)}`, Mesa >= {MESA_MIN})"
    return (
        f"install a GPU driver with its Vulkan ICD, or a Mesa >= {MESA_MIN} build with lavapipe and set "
        f"VK_ICD_FILENAMES to its lvp_icd.*.json (Debian 12: `{INSTALLER}`; Debian 13, Ubuntu 24.10+: "
        f"`apt-get install {' '.join(PACKAGES)}`)"
    )


def _missing_manifests() -> tuple[str, list[str]] | None:
    """(variable, the files it names that do not exist) for the first of ``ICD_ENV`` that names a missing file."""
    for var in ICD_ENV:
        missing = [p for p in os.environ.get(var, "").split(os.pathsep) if p and not Path(p).is_file()]
        if missing:
            return var, missing
    return None


def cause(exc: BaseException) -> str:
    """Why SAPIEN could not render, from its error and the machine's Vulkan driver manifests."""
    named = _missing_manifests()
    if named:
        return f"{named[0]} names {', '.join(named[1])}, which does not exist"
    if "ErrorFeatureNotPresent" in str(exc):
        return (
            f"the Vulkan driver lacks a feature SAPIEN needs (Mesa's lavapipe before {MESA_MIN} lacks "
            f"VK_KHR_external_semaphore_fd)"
        )
    if not any(os.environ.get(var) for var in ICD_ENV) and not any(Path(d).glob("*.json") for d in ICD_DIRS):
        return f"no Vulkan driver is installed (no driver manifest in {' or '.join(ICD_DIRS)})"
    return "no usable Vulkan device"


def render_failure(exc: BaseException, release: dict[str, str] | None = None) -> RenderDeviceError:
    """SAPIEN's render error as one line naming the cause and the fix for this machine."""
    release = os_release() if release is None else release
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    named = _missing_manifests()
    remedy = (
        f"unset {named[0]} or point it at an existing driver manifest, or {fix(release)}" if named else fix(release)
    )
    return RenderDeviceError(
        f"SAPIEN cannot render: {cause(exc)} ({type(exc).__name__}: {first}). Fix: {remedy}; "
        f"then check with `articulated-goal-render-check`"
    )


def is_render_failure(exc: BaseException) -> bool:
    """Whether ``exc`` is SAPIEN failing to find or use a Vulkan device."""
    return isinstance(exc, RuntimeError) and bool(_RENDER_ERRORS.search(str(exc)))


# ------------------------------------------------------------------------------------------------ the installer
def backports_source(apt: Path = APT_SOURCES) -> str | None:
    """The deb822 source of bookworm-backports on the URI and keyring of the system's own Debian source, None when
    a bookworm-backports source exists already; ``RuntimeError`` when there is no Debian source to copy."""
    lists = [apt / "sources.list", *sorted((apt / "sources.list.d").glob("*"))]
    texts = {p: p.read_text(errors="replace") for p in lists if p.is_file()}
    if any("bookworm-backports" in t for t in texts.values()):
        return None
    uri = key = None
    deb822 = texts.get(apt / "sources.list.d" / "debian.sources", "")
    for line in deb822.splitlines():
        if line.startswith("URIs:") and uri is None:
            uri = line.split()[1]
        elif line.startswith("Signed-By:") and key is None and len(line.split()) > 1:
            key = line.split()[1]
    if uri is None:
        for line in texts.get(apt / "sources.list", "").splitlines():
            words = line.split()
            if words[:1] == ["deb"] and "bookworm" in words:
                uri = next((w for w in words[1:] if re.match(r"^[a-z+]+://", w)), None)
                if uri:
                    break
    if uri is None:
        raise RuntimeError(f"found no Debian apt source in {apt} to add bookworm-backports to")
    return "".join(
        [
            "Types: deb\n",
            f"URIs: {uri}\n",
            "Suites: bookworm-backports\n",
            "Components: main\n",
            f"Signed-By: {key}\n" if key else "",
        ]
    )


def install_plan(release: dict[str, str], apt: Path = APT_SOURCES) -> tuple[str | None, list[list[str]]]:
    """(the backports source to write, or None; the apt-get commands) that install the driver on this distro;
    ``RuntimeError`` naming what to do instead where the installer cannot."""
    kind = distro(release)
    if kind == "other" or shutil.which("apt-get") is None:
        raise RuntimeError(
            f"{release.get('PRETTY_NAME', 'this system')} is not a system this installer knows: {fix({})}"
        )
    source = backports_source(apt) if kind == "debian12" else None
    suite = ["-t", "bookworm-backports"] if kind == "debian12" else []
    return source, [["apt-get", "update", "-qq"], ["apt-get", "install", "-y", "-qq", *suite, *PACKAGES]]


def install(dry_run: bool = False, release: dict[str, str] | None = None, apt: Path = APT_SOURCES) -> None:
    """Install the driver (root, or through sudo); ``dry_run`` prints what would run instead."""
    source, commands = install_plan(os_release() if release is None else release, apt)
    sudo = [] if os.geteuid() == 0 or dry_run else ["sudo"]
    if sudo and shutil.which("sudo") is None:
        raise RuntimeError("installing packages needs root (run it as root; there is no sudo)")
    target = apt / BACKPORTS_FILE
    if dry_run:
        if source is not None:
            logger.info(f"write {target}:\n" + "\n".join(f"    {line}" for line in source.splitlines()))
        for command in commands:
            logger.info(" ".join(command))
        return
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    if source is not None:
        logger.info(f"[vulkan-setup] adding bookworm-backports: {target}")
        subprocess.run([*sudo, "tee", str(target)], input=source, text=True, check=True, stdout=subprocess.DEVNULL)
    for command in commands:
        subprocess.run(
            [*sudo, *(["env", "DEBIAN_FRONTEND=noninteractive"] if sudo else []), *command],
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
        )
    version = subprocess.run(["dpkg-query", "-W", "-f=${Version}", PACKAGES[0]], capture_output=True, text=True)
    logger.info(
        f"[vulkan-setup] installed {PACKAGES[0]} {version.stdout.strip() or '(version unknown)'}; check with "
        f"`articulated-goal-render-check`"
    )


def main(argv: list[str] | None = None) -> int:
    from articulated_goal.common.cli import command_parser  # the command line only: envs/scene.py imports this module

    parser = command_parser(__doc__, INSTALLER)
    parser.add_argument("--dry-run", action="store_true", help="print the source file and commands, run nothing")
    args = parser.parse_args(argv)
    try:
        install(args.dry_run)
    except (RuntimeError, OSError) as exc:
        logger.error(f"{INSTALLER}: {exc}")
        return 1
    except subprocess.CalledProcessError as exc:
        logger.error(f"{INSTALLER}: `{' '.join(map(str, exc.cmd))}` failed (exit {exc.returncode})")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
