"""kessel_report: the HTML report of a kessel posterior file or pipeline work folder.

Run as ``/usr/bin/python3 -m kessel_report INPUT [--out DIR]`` (``kessel report`` does this with
PYTHONPATH set to this package's folder). Needs Debian's python3-numpy, python3-h5py and
python3-matplotlib; nothing else, and the page it writes references only its own PNG files.
"""

# Exit codes, as kessel's: 0 done, 2 bad input; 3 a required Python package is missing (kessel
# turns it into its own exit code 2 for `kessel report`, a note in `kessel pipeline`).
EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_MISSING_PACKAGE = 3


class InputError(Exception):
    """A file or folder that is missing or not what kessel writes; the message names it."""
