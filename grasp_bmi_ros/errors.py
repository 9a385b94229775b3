"""The one error type for bad input, shared by every layer and adapter."""


class InputError(ValueError):
    """Bad input: names the offending field and says why it is wrong."""

    def __init__(self, field, reason):
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason
