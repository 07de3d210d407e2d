"""The build's one step beyond pyproject.toml: compile the fiberdesign/fluid LAMMPS fix at install.

``pip install`` (editable too) runs :class:`BuildPlugin` in its build environment, which holds the pinned
lammps wheel (``build-system.requires``); the plugin is compiled against its headers by
``lammps_plugin/build.py`` (the same code that fiberdesign.plugin uses when it must build again at run time)
and lands in the package as ``fiberdesign/lammps_plugin/fiberdesign_fluid.so``. It is not a Python extension
module: setuptools' build_ext is used for where it puts the file and when it runs, not for how it compiles.
"""

import importlib.util
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent


def plugin_build():
    spec = importlib.util.spec_from_file_location("plugin_build", HERE / "lammps_plugin" / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class BuildPlugin(build_ext):
    """Compile the LAMMPS plugin with lammps_plugin/build.py; a missing compiler stops the install there."""

    def get_ext_filename(self, fullname: str) -> str:
        return fullname.replace(".", "/") + ".so"  # a LAMMPS plugin, no Python module: no ABI tag

    def build_extension(self, ext) -> None:
        build = plugin_build()
        try:
            build.compile_plugin(Path(self.get_ext_fullpath(ext.name)))
        except build.PluginBuildError as err:
            raise SystemExit(f"fiberdesign: {err}") from None


setup(ext_modules=[Extension("fiberdesign.lammps_plugin.fiberdesign_fluid", sources=[])],
      cmdclass={"build_ext": BuildPlugin})
