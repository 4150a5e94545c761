import os

os.environ.setdefault("MUJOCO_GL", "egl")

try:
    from hypothesis import settings
except ImportError:  # the property tests skip themselves
    pass
else:
    # `make test` draws the same examples every run (a hash of each test), so it cannot fail
    # by chance; `make test-random` (HYPOTHESIS_PROFILE=random) searches afresh each run.
    settings.register_profile("seeded", derandomize=True, database=None)
    settings.register_profile("random", derandomize=False)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE") or "seeded")
