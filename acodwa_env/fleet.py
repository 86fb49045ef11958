"""The fleet channel: what robots explicitly share with each other and with a fleet server.

The paper's robots carry a wireless module; warehouse fleets talk to a fleet server. A policy
that uses the channel publishes its own data (pose estimate, goal, plan progress) and reads what
the others published, never the simulator's ground truth. The channel is opt-in
(``fleet_channel: true`` in the env config): without it ``EpisodeContext.fleet`` is None and
policies see only their sensors, as in the paper's comparison. A policy that uses it carries
it in its label (``fleet_*``), see docs/planners.md, "Fleet coordination".
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar

_S = TypeVar("_S")


class FleetChannel:
    """A message board for one episode, plus named services (the fleet server) built once.

    What a robot publishes replaces its previous message key by key. Reads return copies, so a
    reader cannot change what another robot published.
    """

    def __init__(self) -> None:
        self._board: dict[str, dict[str, Any]] = {}
        self._services: dict[str, Any] = {}

    def publish(self, agent: str, **data: Any) -> None:
        """Publishes (or updates) ``agent``'s message."""
        self._board.setdefault(agent, {}).update(data)

    def read(self) -> dict[str, dict[str, Any]]:
        """Every robot's last message (copies)."""
        return {a: dict(m) for a, m in self._board.items()}

    def message(self, agent: str) -> Mapping[str, Any]:
        """``agent``'s last message (empty if it published nothing)."""
        return dict(self._board.get(agent, {}))

    def service(self, name: str, factory: Callable[[], _S]) -> _S:
        """The service ``name`` of this episode, built by ``factory`` on first use."""
        if name not in self._services:
            self._services[name] = factory()
        return self._services[name]
