"""The error a bad scene value raises; the CLI prints it as one line and exits 2."""


class SceneError(ValueError):
    """A scene value is missing, of the wrong type, out of range or inconsistent."""

    def __init__(self, field_name: str, problem: str):
        # the CLI prints this as one line on stderr: fold any newline from a wrapped
        # library message (TOML decoder, numpy) into a space
        self.field = field_name
        self.problem = " ".join(str(problem).split())
        super().__init__(f"{field_name} {self.problem}")
