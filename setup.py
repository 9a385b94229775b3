"""ament_python package: pip-installable as well as colcon-buildable."""

from glob import glob
from os.path import isfile

from setuptools import find_packages, setup

PACKAGE = "grasp_bmi_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["robots/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # data_files takes files only: each directory of config/ is listed on its own.
        (f"share/{PACKAGE}/config", [path for path in glob("config/*") if isfile(path)]),
        (f"share/{PACKAGE}/config/meshes", glob("config/meshes/*")),
        (f"share/{PACKAGE}/robots", glob(f"{PACKAGE}/robots/*.urdf")),
    ],
    python_requires=">=3.11",  # enum.StrEnum (grasp_bmi_ros.status)
    install_requires=[
        "numpy",
        "scipy>=1.14",  # Rotation's scalar_first (robot_model)
        "clarabel",
        "cvxpy",
        "pyyaml",
        "lxml",
        "trimesh",
        "shapely",
        "rtree",
        "yourdfpy",
        "python-fcl",
        "matplotlib",
    ],
    # `grasp-bmi reachability --ray`: Ray is 246 MB that nothing else needs.
    extras_require={"ray": ["ray"]},
    zip_safe=True,
    maintainer="grasp_bmi_ros maintainers",
    maintainer_email="maintainers@grasp-bmi-ros.invalid",
    description="Certified force-closure grasp planning by sequential SDP",
    license="BSD-3-Clause",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "grasp-bmi = grasp_bmi_ros.cli:main",
            "grasp_planner = grasp_bmi_ros.node:main",
        ],
    },
)
