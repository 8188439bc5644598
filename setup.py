"""The build's one addition to pyproject.toml: the kernel modules (swarm/kernel.py) compiled
with Cython, each an optional extension, so that a machine without a C compiler installs the
same package as plain Python. Each compiled module's source hash goes into its package's
manifest, by which swarm/kernel.py knows a compiled module is current."""

import json
import runpy
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

kernel = runpy.run_path(str(Path(__file__).parent / "swarm" / "kernel.py"))
KERNEL, MANIFEST = kernel["KERNEL"], kernel["MANIFEST"]
SOURCES = [f"{package.replace('.', '/')}/{module}.py" for package, modules in KERNEL.items()
           for module in modules]


class BuildKernel(build_ext):
    """build_ext, then each package's manifest beside the modules it built."""

    def run(self):
        super().run()
        built: dict[Path, dict[str, str]] = {}
        for ext in self.extensions:
            target = Path(self.get_ext_fullpath(ext.name))
            if target.exists():
                package, _, module = ext.name.rpartition(".")
                src = Path(__file__).parent.joinpath(*package.split("."), f"{module}.py")
                built.setdefault(target.parent, {})[module] = kernel["source_sha"](src)
        for folder, shas in built.items():
            (folder / MANIFEST).write_text(json.dumps(shas, indent=1, sort_keys=True) + "\n")


def extensions():
    try:
        from Cython.Build import cythonize
    except ImportError:  # a build without Cython: the plain package
        return []
    exts = [Extension(src[:-3].replace("/", "."), [src], optional=True) for src in SOURCES]
    # annotation_typing off: a `float` annotation stays a Python float (None allowed), as
    # the plain module has it; binding off: functions as fast as C-level calls allow
    built = cythonize(exts, language_level=3, quiet=True,
                      compiler_directives={"annotation_typing": False, "binding": False})
    for ext in built:  # (cythonize's copies drop the flag)
        ext.optional = True
    return built


setup(ext_modules=extensions(), cmdclass={"build_ext": BuildKernel})
