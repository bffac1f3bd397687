"""Hypothesis on a shared, busy machine: its timing health checks measure the machine's load,
not the code (a too-slow input generation failed a run beside a busy simulation), so they are
off; what the properties assert is unchanged."""

from hypothesis import HealthCheck, settings

settings.register_profile(
    "shared-machine", deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("shared-machine")
