"""Ships the top-level ``conf/`` tree inside the wheel as ``rsac_rl/conf`` (the console scripts look there
first, then in the checkout), so ``rsac-train`` works from a built wheel outside the checkout."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithConf(build_py):
    def run(self) -> None:
        super().run()
        src = Path(__file__).parent / "conf"
        if src.is_dir() and not self.editable_mode:
            dst = Path(self.build_lib) / "rsac_rl" / "conf"
            shutil.rmtree(dst, ignore_errors=True)
            shutil.copytree(src, dst)


setup(cmdclass={"build_py": BuildPyWithConf})
