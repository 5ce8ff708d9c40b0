"""Entry point of ``python3 -m kessel_report``."""
import sys

from kessel_report.cli import main

sys.exit(main(sys.argv[1:]))
