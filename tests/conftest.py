"""Shared test settings: hypothesis runs derandomised on CI, so that its runs are repeatable."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
