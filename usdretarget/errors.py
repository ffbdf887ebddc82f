"""Exception types shared by every layer.

``InputError`` is bad user input (a file, prim, attribute, frame or argument at fault); the CLI turns it into
exit code 2.  It subclasses ``ValueError`` so callers of the pure-numpy model layer can catch one type.
"""


class UsdRetargetError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(UsdRetargetError, ValueError):
    """Bad input: the message names the file, prim, attribute, frame or argument at fault."""


class SchemaRegistrationError(UsdRetargetError, RuntimeError):
    """The usdretarget USD schemas could not be registered (for example pxr was imported and used first)."""


class ExecutionError(UsdRetargetError, RuntimeError):
    """A step failed for a reason other than its input (exit code 1 on the command line)."""
