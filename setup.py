"""ament_python package setup for arm2dof (works with pip and colcon)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "arm2dof"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(
        include=["arm2dof_control", "arm2dof_control.*", "arm2dof_sim", "arm2dof_sim.*"]
    ),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.py"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    python_requires=">=3.10",
    maintainer="arm2dof developers",
    maintainer_email="arm2dof@example.org",
    description="Sliding-mode control (SMC, NISMC, HNISMC) of a 2-DoF arm, with sim and bags.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller_node = arm2dof_control.controller_node:main",
            "sim_node = arm2dof_sim.sim_node:main",
            "recorder_node = arm2dof_control.recorder_node:main",
            "arm2dof = arm2dof_control.cli:main",
        ],
    },
)
