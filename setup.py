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
    built = []
    for src in SOURCES:
        ext = Extension(src[:-3].replace("/", "."), [src], optional=True)
        try:
            # annotation_typing off: a `float` annotation stays a Python float (None
            # allowed), as the plain module has it; the types are the @cython.locals ones
            done = cythonize([ext], language_level=3, quiet=True,
                             compiler_directives={"annotation_typing": False, "binding": False})
        except Exception as e:  # noqa: BLE001 - that module stays plain Python
            print(f"setup.py: {src} not compiled ({type(e).__name__}: {e})")
            continue
        for one in done:  # (cythonize's copies drop the flag)
            one.optional = True
        built.extend(done)
    return built


setup(ext_modules=extensions(), cmdclass={"build_ext": BuildKernel})
