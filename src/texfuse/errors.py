"""The one exception type texfuse raises for bad input.

The CLI turns it into a one-line message and exit status 2; library users can
catch it (it is a ``ValueError``).
"""


class TexfuseError(ValueError):
    """Bad input: a file, a parameter or a combination that texfuse refuses.

    The message is one line and names the file or the parameter.
    """
