from glob import glob

from setuptools import find_packages, setup

package_name = "uav_duel_learner"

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
    description="uav-duel learners (MADDPG, Critic-, Meta-, CM-MADDPG), headless trainer and the central learner node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "learner = uav_duel_learner:learner_main",
            "train = uav_duel_learner.train:main",
        ],
    },
)
