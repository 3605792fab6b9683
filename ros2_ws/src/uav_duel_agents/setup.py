from glob import glob

from setuptools import find_packages, setup

package_name = "uav_duel_agents"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        # the shipped red-team policy and how it was trained (config/fly_shipped.yaml flies it)
        ("share/" + package_name + "/policies", glob("policies/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="uav-duel developers",
    maintainer_email="dev@uav-duel.org",
    description="Decentralised uav-duel actors: one agent node per UAV, policy files, swarm launcher.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "agent = uav_duel_agents:agent_main",
            "swarm = uav_duel_agents.swarm:main",
            "fly = uav_duel_agents.fly:main",
            "play = uav_duel_agents.play:main",
            "keyboard = uav_duel_agents.keyboard:main",
        ],
    },
)
