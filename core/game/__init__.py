"""The puppetry game: gesture vocabulary, recogniser, live spotter and game modes (docs/game.md)."""
