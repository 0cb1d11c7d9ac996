"""User code by import path: `package.module:Name`, resolved like `python -m` does.

The current directory comes first on the search path (a console script such as `cpsnav` does
not put it there by itself), so a scenario run from a project's folder finds that project's
modules, in the launcher and in every agent it starts.
"""

import importlib
import os
import re
import sys

from cpsnav.errors import ConfigError

_PATH = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


def is_import_path(text: str) -> bool:
    """True for `package.module:Name` (a dotted module, a colon, a dotted attribute)."""
    return bool(_PATH.match(text))


def load_object(path: str, what: str) -> object:
    """The object `path` names; ConfigError saying `what` was looked for and why it failed."""
    if not is_import_path(path):
        raise ConfigError(f"{what} {path!r} is not an import path 'package.module:Name'")
    module_name, _, attr = path.partition(":")
    cwd = os.getcwd()
    if cwd not in sys.path:
        sys.path.insert(0, cwd)
    try:
        obj = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        raise ConfigError(f"{what} {path!r}: cannot import {module_name!r}: {e} (searched "
                          f"from the current directory {cwd} and sys.path)") from e
    except Exception as e:  # noqa: BLE001 - any failure of user code at import is reported
        raise ConfigError(f"{what} {path!r}: cannot import {module_name!r}: "
                          f"{type(e).__name__}: {e}") from e
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(f"{what} {path!r}: {module_name!r} has no {attr!r}") from None
    return obj
