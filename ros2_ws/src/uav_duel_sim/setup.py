from glob import glob

from setuptools import find_packages, setup

package_name = "uav_duel_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="uav-duel developers",
    maintainer_email="dev@uav-duel.org",
    description="The uav-duel 3v3 arena: core, arena node, MCAP recorder, replay, analysis, Foxglove viewer.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "arena = uav_duel_sim:arena_main",
            "recorder = uav_duel_sim:recorder_main",
            "replay = uav_duel_sim:replay_main",
            "resim = uav_duel_sim.bag.resim:main",
            "analyze = uav_duel_sim.bag.analyze:main",
            "viewer = uav_duel_sim.viewer.viewer_node:main",
            "bag_scene = uav_duel_sim.viewer.bag_scene:main",
        ],
    },
)
