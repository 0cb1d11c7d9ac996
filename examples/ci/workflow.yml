# A CI workflow (GitHub Actions) that replays lossy scenarios from fixed seeds and fails when
# the robot gets worse. Copy it to .github/workflows/cpsnav.yml in your repository and adapt
# the install step and the test folder to your layout.
#
# What is deterministic, so what a golden hash may pin: lockstep runs give the same summary
# and content hash on any transport (inproc or zenoh) and any machine, given the same
# versions of cpsnav, numpy, pymunk and opencv (summary.json records them; a golden drift
# names any that changed). Realtime runs are not, except their loss fates (drawn from the
# seed): pin realtime runs with expectations, never with a golden hash.
name: cpsnav

on:
  push:
  pull_request:

jobs:
  replay:
    runs-on: ubuntu-latest
    timeout-minutes: 20
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      # cpsnav from your checkout (it registers the pytest plugin); or pin it, and the
      # versions the hash depends on, in a requirements file: pip install -r requirements.txt
      - name: Install
        run: |
          python -m pip install --upgrade pip
          python -m pip install ".[dev]"

      # examples/ci: your copy of the example (its conftest.py keeps the golden file beside
      # the tests). A drift prints both hashes and the first diverging message; if the change
      # is intended, refresh the golden file with --cpsnav-update-golden and commit it.
      - name: Replay lossy scenarios
        run: python -m pytest -q examples/ci
