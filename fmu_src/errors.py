"""Exceptions of the FMU build: one base, subclasses of the right built-ins."""


class FmuError(Exception):
    """Base of every error raised by :mod:`fmu_src`."""


class FmuBuildError(FmuError, ValueError):
    """An FMU could not be built, or the built FMU does not validate.

    Parameters
    ----------
    message : str
        What went wrong.
    problems : list of str, optional
        The individual problems (for example from ``fmpy.validation.validate_fmu``).
    """

    def __init__(self, message: str, problems: list[str] | None = None) -> None:
        self.problems = list(problems or [])
        text = message
        if self.problems:
            text += ":\n  - " + "\n  - ".join(self.problems)
        super().__init__(text)


class FmuResourceError(FmuError, ValueError):
    """A resource the FMU needs (for example the model file) is missing or invalid."""
