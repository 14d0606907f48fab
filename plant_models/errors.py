"""Exceptions of :mod:`plant_models`: one base, subclasses of the right built-ins."""


class PlantError(Exception):
    """Base of every error raised by :mod:`plant_models`."""


class PlantValueError(PlantError, ValueError):
    """An argument, configuration value or input array is invalid."""


class PlantFileError(PlantError, ValueError):
    """A data file (for example the normative gait curves) is missing or malformed."""
