"""Only what pyproject.toml cannot say: install ``magnav_gym_autoregister.pth`` into site-packages (in
wheels and in editable installs), so that the env ids are registered in every process that imports
gymnasium (see ``_magnav_gym_hook.py``). Everything else is in pyproject.toml."""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

PTH = "magnav_gym_autoregister.pth"


class BuildPyWithPth(build_py):
    def run(self):
        super().run()
        self.copy_file(PTH, str(Path(self.build_lib) / PTH), preserve_mode=0)


cmdclass = {"build_py": BuildPyWithPth}

try:  # editable installs (PEP 660) build their own wheel: add the .pth file to it
    from setuptools.command.editable_wheel import editable_wheel
    from wheel.wheelfile import WheelFile

    class EditableWheelWithPth(editable_wheel):
        def _create_wheel_file(self, bdist_wheel):
            path = super()._create_wheel_file(bdist_wheel)
            with WheelFile(path, "a") as wf:
                wf.write(PTH, PTH)
            return path

    cmdclass["editable_wheel"] = EditableWheelWithPth
except ImportError:
    pass

setup(cmdclass=cmdclass)
