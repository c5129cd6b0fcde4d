"""``python -m core game``: the puppetry game (implemented in core/game/cli.py, with the rest of the game)."""

from core.game.cli import register  # noqa: F401  (discovered by core.cli)
