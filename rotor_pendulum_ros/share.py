"""Where the package's shared files (sample bag, configs, launch files) are: the source
tree, a colcon install (``<prefix>/share/rotor_pendulum_ros``, found through the ament
index or beside the installed Python package), or a pip install (``sys.prefix/share``)."""

from __future__ import annotations

import os
import sys

from .core.errors import ConfigError

PACKAGE = "rotor_pendulum_ros"
_HERE = os.path.dirname(os.path.abspath(__file__))


def share_dirs():
    """Candidate share directories, most specific first."""
    out = []
    src = os.path.dirname(_HERE)
    if os.path.isfile(os.path.join(src, "package.xml")) and os.path.isfile(
        os.path.join(src, "setup.py")
    ):
        out.append(src)  # a source checkout
    # <prefix>/lib/python3.X/site-packages/rotor_pendulum_ros -> <prefix>/share/rotor_pendulum_ros
    prefix = os.path.abspath(os.path.join(_HERE, "..", "..", "..", ".."))
    out.append(os.path.join(prefix, "share", PACKAGE))
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            out.append(get_package_share_directory(PACKAGE))
        except (
            PackageNotFoundError,
            ValueError,
            LookupError,
            OSError,
        ):  # OSError: no AMENT_PREFIX_PATH
            pass
    except ImportError:
        pass
    out.append(os.path.join(sys.prefix, "share", PACKAGE))
    seen, unique = set(), []
    for d in out:
        if d not in seen:
            seen.add(d)
            unique.append(d)
    return unique


def share_path(*parts):
    """The first existing ``<share>/<parts>``; ConfigError naming where it looked."""
    tried = []
    for d in share_dirs():
        p = os.path.join(d, *parts)
        if os.path.exists(p):
            return p
        tried.append(p)
    raise ConfigError("/".join(parts), "(shared file)", "not found in " + ", ".join(tried))
