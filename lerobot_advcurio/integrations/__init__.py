"""What adapts the project to LeRobot: the ``advcurio`` env config, the ``advcurio_sim`` robot, and
the registration the plugin runs when LeRobot (or anyone) imports :mod:`lerobot_advcurio`."""


def __getattr__(name: str):
    # LeRobot's make_robot_from_config looks the robot class up in its config's package.
    if name == "AdvCurioSimRobot":
        from lerobot_advcurio.integrations.lerobot_robot import AdvCurioSimRobot

        return AdvCurioSimRobot
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
