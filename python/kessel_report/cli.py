"""The command line of kessel_report: arguments, the check for the packages it needs, and the
exit codes (kessel_report.EXIT_*). Only the standard library is imported before the check."""
import argparse
import importlib
import os
import sys

from kessel_report import EXIT_BAD_INPUT, EXIT_MISSING_PACKAGE, EXIT_OK, InputError

# The modules the report needs, with the Debian package of each.
REQUIRED = (("numpy", "python3-numpy"), ("h5py", "python3-h5py"),
            ("matplotlib", "python3-matplotlib"))


def missing_packages():
    missing = []
    for module, package in REQUIRED:
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(package)
    return missing


def write(input_path, out=None):
    """The report of a posterior file or a pipeline work folder; returns the page's path."""
    from kessel_report.report import posterior_report
    from kessel_report.workdir import workdir_report
    if not os.path.exists(input_path):
        raise InputError(f"{input_path}: no such file or folder")
    if os.path.isdir(input_path):
        return workdir_report(input_path, out or input_path)
    return posterior_report(input_path, out or os.path.dirname(os.path.abspath(input_path)))


def main(argv):
    parser = argparse.ArgumentParser(
        prog="kessel report",
        description="An HTML report (report.html and report/*.png) of a kessel posterior file "
                    "or pipeline work folder.")
    parser.add_argument("input", help="a posterior file (posterior.h5) or a pipeline work folder")
    parser.add_argument("--out", help="the folder to write into (default: the posterior file's "
                                      "folder, or the work folder)")
    args = parser.parse_args(argv)
    missing = missing_packages()
    if missing:
        print(f"kessel: report: {sys.executable} lacks {', '.join(missing)} "
              f"(apt-get install {' '.join(missing)})", file=sys.stderr)
        return EXIT_MISSING_PACKAGE
    try:
        path = write(args.input, args.out)
    except InputError as e:
        print(f"kessel: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:  # an output folder that cannot be written, a file that vanished
        print(f"kessel: {e.filename or args.out}: {e.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"kessel report: wrote {path}")
    return EXIT_OK
