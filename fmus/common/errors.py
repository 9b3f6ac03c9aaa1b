"""Error types shared by every model.

Configuration errors are found at set-up (before the first step) and say what to do.
Step errors are raised when a step cannot produce a meaningful result (for example a NaN input);
a step never silently returns garbage.
"""


class ConfigError(ValueError):
    """A parameter or input file is wrong; the message names it and says what was expected."""


class StepError(RuntimeError):
    """A simulation step could not be computed (bad input value, propagation failure)."""


def require_finite(name, values):
    """Raise :class:`StepError` naming ``name`` if any entry of ``values`` is NaN or infinite.

    ``values`` is a float or a sequence of floats. Returns nothing.
    """
    try:
        items = list(values)
    except TypeError:
        items = [values]
    for i, v in enumerate(items):
        if v != v or v in (float("inf"), float("-inf")):
            where = f"{name}[{i + 1}]" if len(items) > 1 else name
            raise StepError(f"input {where} is {v}: a finite number is required "
                            "(check what is connected to it)")
