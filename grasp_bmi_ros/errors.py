"""The one error type for bad input, shared by every layer and adapter."""


class InputError(ValueError):
    """Bad input: names the offending field and says why it is wrong."""

    def __init__(self, field, reason):
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


def key_field(key):
    """Return a mapping's key as a field name; an empty, blank or unprintable one as repr.

    Quoted, the error names it, and a newline in it cannot break the one-line message.
    """
    plain = isinstance(key, str) and key and key.strip() == key and key.isprintable()
    return key if plain else repr(key)
