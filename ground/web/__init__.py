"""The operator's live view in a browser: a read-only page of the fleet on the plant, served by
the operator process itself (`pvswarm mission watch`, `pvswarm sim --web`)."""

from ground.web.access import DEFAULT_PORT, Bind, parse_bind
from ground.web.server import LiveView

__all__ = ["DEFAULT_PORT", "Bind", "LiveView", "parse_bind"]
