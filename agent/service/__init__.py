"""Running the agent as a systemd service: readiness, status and watchdog notifications."""

from agent.service.notify import SystemdNotifier

__all__ = ["SystemdNotifier"]
