"""What every command's parser shares: the one-line-error parser and the number types.

A mistake on the command line costs one line on stderr and exit status 2, so a typo costs
seconds, not a half-finished batch.
"""

import argparse
import math
import re

# argparse takes "-1e-3" and "-inf" for options (its own pattern knows only "-1" and "-1.5"), so
# "--rotation -1e-3 0 0" would fail with "expected 3 arguments"; this one lets every negative number
# through to the type, which then says what is wrong with it
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class OneLineParser(argparse.ArgumentParser):
    """argparse whose mistakes are one line; the usage is printed only where an argument is
    missing, the one mistake the usage answers."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message):
        if "required" in message or "expected" in message:
            super().error(message)
        self.exit(2, f"{self.prog}: error: {message}\n")


def finite_number(text):
    value = _parsed(text, float, "a number")
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def non_negative_number(text):
    value = finite_number(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative")
    return value


def positive_number(text):
    value = finite_number(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number (a probe at 0 gives no light)")
    return value


def angle_scale(text):
    value = _parsed(text, float, "a number")
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is not a positive number (for angle 0 use hard shadows)")
    return value


def positive_int(text):
    value = _parsed(text, int, "a whole number")
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is less than 1")
    return value


def percent(text):
    value = positive_int(text)
    if value > 100:
        raise argparse.ArgumentTypeError(f"{value} is more than 100")
    return value


def choice_of(names, what):
    """An argparse type for one of ``names`` in any case, given back as spelled in ``names``."""
    folded = {name.lower(): name for name in names}

    def choose(text):
        if text.lower() not in folded:
            raise argparse.ArgumentTypeError(f"unknown {what} {text!r} (supported: {', '.join(names)})")
        return folded[text.lower()]

    choose.__name__ = what  # argparse names the type in its own messages
    return choose


def _parsed(text, kind, what):
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
