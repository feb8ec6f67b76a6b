"""One error base for the toolkit; the CLI turns every `T2RError` into one line and exit code 2."""

from __future__ import annotations


class T2RError(Exception):
    """Base of every error a user can cause (bad file, unknown name, missing input)."""


class ConfigError(T2RError):
    """A declarative file (hand, layout, task) is invalid.

    Carries the file, the field path inside it and a message, and prints as
    ``FILE: FIELD: message`` so that editors and humans can jump to the mistake.
    """

    def __init__(self, file: str, field: str, message: str):
        self.file = str(file)
        self.field = field
        self.message = message
        super().__init__(f"{self.file}: {field}: {message}" if field else f"{self.file}: {message}")


class ConfigErrors(T2RError):
    """Several `ConfigError`s found in one pass (``t2r hands check`` reports them all)."""

    def __init__(self, errors: list[ConfigError]):
        self.errors = list(errors)
        super().__init__("\n".join(str(e) for e in self.errors))


class PluginError(T2RError):
    """A plugin is broken, or two plugins register the same name."""


class UnknownNameError(T2RError, KeyError):
    """A name (hand, layout, task, driver, ...) that no plugin registered; the message lists the registered ones
    and, for a misspelling, the closest: ``no hand named 'leapp'; registered: leap, leap_right; did you mean
    'leap'?``."""

    def __init__(self, kind: str, name: str, valid: list[str]):
        import difflib

        self.kind, self.name, self.valid = kind, name, sorted(valid)
        self.suggestions = difflib.get_close_matches(str(name), self.valid, n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(map(repr, self.suggestions))}?" if self.suggestions else ""
        super().__init__(f"no {kind} named {name!r}; registered: {', '.join(self.valid) or '(none)'}{hint}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


def did_you_mean(name: str, valid: list[str], limit: int = 12) -> str:
    """A short list of the valid names, closest first, for error messages."""
    import difflib

    close = difflib.get_close_matches(name, valid, n=3, cutoff=0.5)
    rest = [v for v in sorted(valid) if v not in close]
    shown = close + rest
    more = len(shown) - limit
    text = ", ".join(shown[:limit])
    return text + (f", ... ({more} more)" if more > 0 else "")
