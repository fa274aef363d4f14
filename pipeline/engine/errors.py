"""One exception family for every user-facing mistake, so the CLI maps all of them to exit code 2."""


class PipelineError(Exception):
    """Bad input: a config key, a file, a robot description or an array. The message names the thing."""


class ConfigError(PipelineError, ValueError):
    """params.yaml (or a profile) is invalid; the message starts with the dotted key path."""


class RobotError(PipelineError, ValueError):
    """The URDF, a mesh, a joint name, a sampling range or a geometry name is unusable."""
