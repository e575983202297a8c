"""Build control_msgs (FollowJointTrajectory and its two tolerance messages) into a prefix,
from test/data/control_msgs, with the venv's rosidl generators and gcc/g++.

There is no ament_cmake in the PyPI stack, so no colcon/CMake build: the rosidl generators'
Python entry points (C structs, the C typesupport dispatcher, introspection and Fast-CDR
typesupports, the Python bindings) write the sources, and gcc/g++ compile them against the
headers and libraries of the venv, laid out as an ament prefix:
``<prefix>/lib/libcontrol_msgs__*.so``, ``<prefix>/python/control_msgs/`` and the ament
index marker. :func:`build` raises :class:`Unavailable` (one line: what is missing) when a
tool is absent. A process using the result needs ``<prefix>/python`` on ``sys.path``, the
prefix first on ``AMENT_PREFIX_PATH`` and ``<prefix>/lib`` on ``LD_LIBRARY_PATH`` (or the
libraries loaded first, :func:`preload`: the typesupport dispatcher dlopens them by name).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

PACKAGE = "control_msgs"
DATA = Path(__file__).resolve().parents[1] / "data" / PACKAGE
INTERFACES = ("msg/JointTolerance.msg", "msg/JointComponentTolerance.msg",
              "action/FollowJointTrajectory.action")  # fmt: skip
#: Packages the interfaces (and an action's service and feedback types) use.
DEPENDS = ("trajectory_msgs", "builtin_interfaces", "std_msgs", "geometry_msgs", "action_msgs",
           "unique_identifier_msgs", "service_msgs")  # fmt: skip
TYPESUPPORTS = ("c", "introspection_c", "fastrtps_c")
#: Longest a compiler call may take (s).
COMPILE_TIMEOUT = 300


class Unavailable(Exception):
    """The build cannot run here (the message names what is missing)."""


def _venv() -> Path:
    return Path(sys.prefix)


def check_tools() -> None:
    """Raise :class:`Unavailable` unless gcc, g++, Python's and numpy's headers and the
    rosidl generators are here."""
    for tool in ("gcc", "g++"):
        if shutil.which(tool) is None:
            raise Unavailable(f"no {tool} on PATH")
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file():
        raise Unavailable("no Python.h (Python development headers)")
    try:
        import numpy  # noqa: F401
        import rosidl_generator_c.cli  # noqa: F401
        import rosidl_generator_py.cli  # noqa: F401
    except ImportError as exc:
        raise Unavailable(f"rosidl generator missing: {exc}") from None
    venv = _venv()
    for dep in DEPENDS:
        if not (venv / "include" / dep).is_dir():
            raise Unavailable(f"no headers of {dep} in {venv / 'include'}")


def _generate(out: Path) -> None:
    from importlib.metadata import entry_points

    from rosidl_generator_c.cli import GenerateC
    from rosidl_generator_py.cli import GeneratePython

    files = [f"{DATA}:{name}" for name in INTERFACES]
    include = [str(_venv() / "share")]
    GenerateC("c").generate(PACKAGE, files, include, out / "c")
    GeneratePython("py").generate(PACKAGE, files, include, out / "py")
    group = "rosidl_cli.command.generate.typesupport_extensions"
    found = {e.name: e for e in entry_points(group=group)}
    for name in TYPESUPPORTS:
        if name not in found:
            raise Unavailable(f"no rosidl typesupport generator {name!r}")
        found[name].load()(name).generate(PACKAGE, files, include, out / f"ts_{name}")


def _compile(cmd: list[str]) -> None:
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT, check=False)
    if res.returncode != 0:
        tail = (res.stderr or res.stdout).strip().splitlines()[-5:]
        raise RuntimeError(f"{cmd[0]} failed: " + " | ".join(tail))


def build(prefix: Path) -> Path:
    """Build control_msgs into ``prefix`` (module docstring); return ``prefix``."""
    check_tools()
    import numpy

    venv = _venv()
    gen = prefix / "gen"
    _generate(gen)
    inc = prefix / "include"
    pkg_inc = inc / PACKAGE
    for part in ("c", *(f"ts_{t}" for t in TYPESUPPORTS)):
        for h in (gen / part).rglob("*.h"):
            rel = h.relative_to(gen / part)
            if rel.parts[0] == "tmp":
                continue
            (pkg_inc / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(h, pkg_inc / rel)
    lib = prefix / "lib"
    lib.mkdir(parents=True, exist_ok=True)
    flags = ["-shared", "-fPIC", "-O1", f"-I{inc}", f"-I{venv / 'include'}"]
    flags += [f"-I{p}" for p in sorted((venv / "include").iterdir()) if p.is_dir()]
    flags += [f"-I{sysconfig.get_paths()['include']}", f"-I{numpy.get_include()}"]
    link = [f"-L{lib}", f"-L{venv / 'lib'}", f"-Wl,-rpath,{lib}", f"-Wl,-rpath,{venv / 'lib'}"]

    def deps(kind: str) -> list[str]:
        return [f"-l{d}__rosidl_{kind}" for d in DEPENDS]

    def shared(name: str, sources: list[Path], libs: list[str], cxx: bool = False) -> None:
        out = lib / f"lib{PACKAGE}__{name}.so"
        cc = ["g++", "-std=c++17"] if cxx else ["gcc"]
        soname = [f"-Wl,-soname,{out.name}"]
        _compile([*cc, *flags, *soname, "-o", str(out), *map(str, sources), *link, *libs])

    runtime = ["-lrosidl_runtime_c", "-lrcutils"]
    own_c = [f"-l{PACKAGE}__rosidl_generator_c"]
    c_sources = sorted((gen / "c").rglob("*.c"))
    shared("rosidl_generator_c", c_sources, [*runtime, *deps("generator_c")])
    shared(
        "rosidl_typesupport_introspection_c",
        sorted((gen / "ts_introspection_c").rglob("*.c")),
        [*own_c, "-lrosidl_typesupport_introspection_c", *runtime,
         *deps("typesupport_introspection_c"), *deps("generator_c")],
    )  # fmt: skip
    shared(
        "rosidl_typesupport_fastrtps_c",
        sorted((gen / "ts_fastrtps_c").rglob("*.cpp")),
        [*own_c, "-lrosidl_typesupport_fastrtps_c", "-lrosidl_typesupport_fastrtps_cpp",
         "-lfastcdr", "-lrmw", *runtime, *deps("typesupport_fastrtps_c"), *deps("generator_c")],
        cxx=True,
    )  # fmt: skip
    shared(
        "rosidl_typesupport_c",
        sorted((gen / "ts_c").rglob("*.cpp")),
        [*own_c, "-lrosidl_typesupport_c", "-lrcpputils", *runtime,
         *deps("typesupport_c"), *deps("generator_c")],
        cxx=True,
    )  # fmt: skip
    py_sources = sorted(p for p in (gen / "py").rglob("_*_s.c"))
    shared(
        "rosidl_generator_py",
        py_sources,
        [*own_c, *runtime, *deps("generator_c"), *deps("generator_py")],
    )
    pkg = prefix / "python" / PACKAGE
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text("")
    for sub in ("msg", "action"):
        shutil.copytree(gen / "py" / sub, pkg / sub, dirs_exist_ok=True)
    ext = sysconfig.get_config_var("EXT_SUFFIX")
    for ts in TYPESUPPORTS:
        src = gen / "py" / f"_{PACKAGE}_s.ep.rosidl_typesupport_{ts}.c"
        out = pkg / f"{PACKAGE}_s__rosidl_typesupport_{ts}{ext}"
        libs = [f"-l{PACKAGE}__rosidl_generator_py", f"-l{PACKAGE}__rosidl_typesupport_{ts}",
                *own_c, *runtime]  # fmt: skip
        _compile(["gcc", *flags, "-o", str(out), str(src), *link, *libs])
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.touch()
    (prefix / "share" / PACKAGE).mkdir(parents=True, exist_ok=True)
    return prefix


def preload(prefix: Path) -> None:
    """Load the built libraries into this process (RTLD_GLOBAL), so the typesupport
    dispatcher's dlopen by name finds them without ``LD_LIBRARY_PATH``."""
    lib = prefix / "lib"
    for name in ("rosidl_generator_c", "rosidl_typesupport_introspection_c",
                 "rosidl_typesupport_fastrtps_c", "rosidl_typesupport_c",
                 "rosidl_generator_py"):  # fmt: skip
        ctypes.CDLL(str(lib / f"lib{PACKAGE}__{name}.so"), mode=ctypes.RTLD_GLOBAL)
